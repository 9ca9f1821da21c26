//! Scene assembly: a parsed BDDL problem plus an embodiment become one MJCF model, composed the
//! way LIBERO composes it through robosuite (arena, robot with mount and gripper, objects, then
//! fixtures), so that names, body order and qpos layout match LIBERO's.

use std::path::{Path, PathBuf};

use crate::data::{AssetError, DataRoot};
use crate::task::SceneVariation;
use crate::task::bddl::Problem;
use embodiment::EmbodimentError;
use mjcf::{Element, MjcfError, MujocoXml, add_prefix, fmt_vec, parse_vec, recolor_collision_geoms};
use objects::{Category, Registry};

mod arena;
pub mod embodiment;
pub mod liberoplus;
pub mod mjcf;
pub mod model_cache;
pub mod objects;
pub mod problem_class;
mod robot;

use arena::{base_model, build_arena};
pub use embodiment::EmbodimentSpec;
pub use problem_class::{Arena, PROBLEM_CLASSES, ProblemClass, ZoneFrame, problem_class};

/// robosuite's colour for the environment's collision geoms.
const ENVIRONMENT_COLLISION_RGBA: &str = "0.5 0.5 0 1";

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error(transparent)]
    Asset(#[from] AssetError),
    #[error(transparent)]
    Mjcf(#[from] MjcfError),
    #[error(transparent)]
    Embodiment(#[from] EmbodimentError),
    #[error("{bddl}: unsupported problem class '{class}' (supported: {supported})")]
    ProblemClass { bddl: PathBuf, class: String, supported: String },
    #[error("{bddl}: unknown object category '{category}' for '{name}' (not in assets/objects.toml)")]
    Category { bddl: PathBuf, name: String, category: String },
    #[error("{bddl}: {message}")]
    Problem { bddl: PathBuf, message: String },
    #[error("MuJoCo could not compile the scene for {bddl}: {message}")]
    Compile { bddl: PathBuf, message: String },
}

/// A movable object or fixture of the scene, with LIBERO's names.
#[derive(Debug, Clone)]
pub struct SceneObject {
    pub name: String,
    pub category: String,
    pub is_fixture: bool,
    /// `{name}_main`, the body whose position LIBERO's predicates use.
    pub root_body: String,
    /// Every joint of the object's tree, in document order (the free joint last).
    pub joints: Vec<String>,
    /// The free joint LIBERO adds to movable objects.
    pub free_joint: Option<String>,
    pub bottom_offset: [f64; 3],
    pub top_offset: [f64; 3],
    pub horizontal_radius: f64,
    /// The category's facts from `assets/objects.toml` (articulation thresholds, ...).
    pub info: Category,
}

/// A region site predicates can refer to (`flat_stove_1_cook_region`, `main_table_plate_region`).
#[derive(Debug, Clone)]
pub struct SceneRegion {
    pub name: String,
    /// The object or fixture the site belongs to; `None` for workspace TargetZones.
    pub parent: Option<String>,
    /// Half sizes used by LIBERO's `in_box`/`under` tests.
    pub size: [f64; 3],
    /// Joints of the body that holds the site (drawers), for Open/Close on a region.
    pub joints: Vec<String>,
}

/// LIBERO-prefixed names of the robot's parts.
#[derive(Debug, Clone)]
pub struct RobotNames {
    pub arm_joints: Vec<String>,
    pub arm_actuators: Vec<String>,
    pub gripper_joints: Vec<String>,
    pub gripper_actuators: Vec<String>,
    pub grip_site: String,
    pub hand_body: String,
    pub wrist_camera: String,
}

/// A fully assembled scene, ready to compile.
#[derive(Debug, Clone)]
pub struct Scene {
    pub bddl: PathBuf,
    pub problem: Problem,
    pub class: &'static ProblemClass,
    pub embodiment: EmbodimentSpec,
    pub mjcf: String,
    /// Movable objects then fixtures, in LIBERO's order (which is also the qpos order).
    pub objects: Vec<SceneObject>,
    pub regions: Vec<SceneRegion>,
    pub robot: RobotNames,
    /// Sites robosuite hides at reset (`visualize` with everything off): the robot's, the
    /// gripper's and every object's.
    pub hidden_sites: Vec<String>,
    /// Bodies added out of sight for perturbations to place (`SceneVariation::Props`).
    pub props: Vec<String>,
}

impl Scene {
    pub fn object(&self, name: &str) -> Option<&SceneObject> {
        self.objects.iter().find(|o| o.name == name)
    }

    pub fn region(&self, name: &str) -> Option<&SceneRegion> {
        self.regions.iter().find(|r| r.name == name)
    }

    /// The MuJoCo model (from the on-disk cache when this scene was compiled before), its
    /// offscreen buffer `offscreen_size` square: the largest image a renderer of it may draw.
    pub fn compile(&self, offscreen_size: usize) -> Result<mujoco_rs::prelude::MjModel, SceneError> {
        let mut model = model_cache::compiled(&self.mjcf, || {
            mujoco_rs::prelude::MjModel::from_xml_string(&self.mjcf)
                .map_err(|e| SceneError::Compile { bddl: self.bddl.clone(), message: e.to_string() })
        })?;
        // SAFETY: two plain integers of the model owned here (what `<global offwidth offheight>`
        // sets), read by MuJoCo only when a rendering context is made for the model.
        let global = unsafe { &mut model.ffi_mut().vis.global };
        (global.offwidth, global.offheight) = (offscreen_size as i32, offscreen_size as i32);
        Ok(model)
    }
}

/// Builds the MJCF for `problem` with `embodiment`, as LIBERO's `BDDLBaseDomain._load_model` does.
/// Floor and wall style names that replace the problem class's (Background variations).
#[derive(Debug, Clone, Copy, Default)]
pub struct Styles<'a> {
    pub floor: Option<&'a str>,
    pub wall: Option<&'a str>,
    /// A scene XML that replaces the problem class's (LIBERO-Plus's light and background classes).
    pub scene_xml: Option<&'a Path>,
    /// Floor and wall texture files that replace a style's (LIBERO-Plus's styles LIBERO lacks).
    pub floor_texture: Option<&'a Path>,
    pub wall_texture: Option<&'a Path>,
}

pub fn assemble(
    data: &DataRoot,
    bddl: &Path,
    problem: &Problem,
    embodiment: &EmbodimentSpec,
    registry: &Registry,
    styles: Styles,
    variations: &[SceneVariation],
) -> Result<Scene, SceneError> {
    let class = problem_class(&problem.problem_class).ok_or_else(|| SceneError::ProblemClass {
        bddl: bddl.to_path_buf(),
        class: problem.problem_class.clone(),
        supported: PROBLEM_CLASSES.iter().map(|c| c.name).collect::<Vec<_>>().join(", "),
    })?;
    let problem_err = |message: String| SceneError::Problem { bddl: bddl.to_path_buf(), message };

    let (robot_xml, robot, mut hidden_sites) = robot::build_robot(data, embodiment, class)?;
    let mut arena = build_arena(data, class, styles).map_err(|e| match e {
        SceneError::Problem { message, .. } => problem_err(message),
        other => other,
    })?;

    let goal = crate::task::goal::Goal::of(problem, class.workspace);
    let mut scales: Vec<(String, [f64; 3], bool)> = Vec::new();
    for v in variations {
        if let SceneVariation::Scale { object, factors, sites } = v {
            scales.extend(goal.resolve(object).into_iter().map(|n| (n, *factors, *sites)));
        }
    }
    let props: Vec<&crate::task::variation::Prop> = variations.iter().flat_map(|v| v.props()).collect();
    let mut objects = Vec::new();
    let mut object_trees = Vec::new();
    let placed = problem.objects.iter().map(|i| (i, false));
    let fixtures = problem.fixtures.iter().filter(|f| f.category != class.arena_category).map(|i| (i, true));
    let assets: Vec<(&String, &PathBuf, f64, bool)> = variations
        .iter()
        .filter_map(|v| match v {
            SceneVariation::Asset { name, xml, scale, replace } => Some((name, xml, *scale, *replace)),
            _ => None,
        })
        .collect();
    for (inst, is_fixture) in placed.chain(fixtures) {
        let category = registry.get(&inst.category).ok_or_else(|| SceneError::Category {
            bddl: bddl.to_path_buf(),
            name: inst.name.clone(),
            category: inst.category.clone(),
        })?;
        // A replacement model keeps the object's name, joint and category facts.
        let replaced = assets.iter().find(|a| a.3 && *a.0 == inst.name);
        let category = match replaced {
            Some(a) => &Category { xml: a.1.clone(), ..category.clone() },
            None => category,
        };
        let mut loaded = load_object(data, &inst.name, &inst.category, category, is_fixture)?;
        if let Some(a) = replaced {
            mjcf::scale(&mut loaded.body, loaded.file.section_mut("asset"), [a.2; 3], false);
        }
        for (_, factors, sites) in scales.iter().filter(|(n, ..)| *n == inst.name) {
            mjcf::scale(&mut loaded.body, loaded.file.section_mut("asset"), *factors, *sites);
        }
        hidden_sites.extend(site_names(&loaded.body));
        objects.push(loaded.info);
        object_trees.push((loaded.file, loaded.body));
    }

    // Injected models: welded to the world, out of sight until placed.
    for (name, xml, scale, _) in assets.iter().filter(|a| !a.3) {
        let mut loaded = load_object(data, name, "perturbation_asset", &Category::custom((*xml).clone()), true)?;
        mjcf::scale(&mut loaded.body, loaded.file.section_mut("asset"), [*scale; 3], false);
        loaded.body.set("pos", "0 0 -5");
        hidden_sites.extend(site_names(&loaded.body));
        objects.push(loaded.info);
        object_trees.push((loaded.file, loaded.body));
    }

    let mut regions = Vec::new();
    for (key, region) in &problem.regions {
        if region.target == class.workspace {
            let zone = target_zone(class, key, region)?;
            let body = arena
                .worldbody_mut()
                .find_named_mut("body", class.zone_body)
                .ok_or_else(|| problem_err(format!("arena has no body '{}' for region '{key}'", class.zone_body)))?;
            body.children.push(zone.site);
            regions.push(zone.region);
        } else if let Some(idx) = objects.iter().position(|o| o.name == region.target)
            && let Some(mut r) = object_site_region(key, &object_trees[idx].0, &region.target)
        {
            for (_, f, _) in scales.iter().filter(|(n, _, sites)| *sites && *n == region.target) {
                r.size = std::array::from_fn(|i| r.size[i] * f[i]);
            }
            regions.push(r);
        }
    }

    let mut model = base_model(data);
    model.merge(&arena, None)?;
    model.merge(&robot_xml, None)?;
    for (file, body) in object_trees {
        model.merge_assets(file.section("asset"));
        model.worldbody_mut().children.push(body);
    }
    model.worldbody_mut().children.extend(props.iter().map(|p| prop_body(p)));

    Ok(Scene {
        bddl: bddl.to_path_buf(),
        problem: problem.clone(),
        class,
        embodiment: embodiment.clone(),
        mjcf: model.root.to_xml(),
        objects,
        regions,
        robot,
        hidden_sites,
        props: props.iter().map(|p| p.name.clone()).collect(),
    })
}

/// A prop's body: its box as a collision geom and, as robosuite's `duplicate_collision_geoms`
/// adds, a visual copy (cameras draw visual geoms only).
fn prop_body(p: &crate::task::variation::Prop) -> Element {
    let geom = |suffix: &str, group: &str| {
        let g = Element::new("geom")
            .with("name", format!("{}_{suffix}", p.name))
            .with("type", "box")
            .with("group", group)
            .with("pos", fmt_vec(&[0.0, 0.0, p.lift]))
            .with("size", fmt_vec(&p.half_size))
            .with("rgba", fmt_vec(&p.rgba));
        if group == "1" || !p.collides { g.with("contype", "0").with("conaffinity", "0") } else { g }
    };
    let mut body = Element::new("body").with("name", p.name.as_str()).with("pos", "0 0 -5");
    body.children.extend([geom("col", "0"), geom("vis", "1")]);
    body
}

pub(super) fn site_names(root: &Element) -> Vec<String> {
    let mut names = Vec::new();
    root.walk(&mut |e| {
        if e.tag == "site" {
            names.extend(e.get("name").map(str::to_string));
        }
    });
    names
}

/// robosuite's `MujocoXMLModel.__init__`: default geom names, prefix, collision colour.
pub(crate) fn load_model(file: &Path, prefix: &str, rgba: &str) -> Result<MujocoXml, SceneError> {
    let mut xml = MujocoXml::load(file)?;
    let mut counters = [0usize; 2];
    xml.root.walk_mut(&mut |e| {
        if e.tag == "geom" && e.get("name").is_none() {
            let (slot, kind) = if e.get("group") == Some("1") { (1, "vis") } else { (0, "col") };
            e.set("name", format!("g{}_{kind}", counters[slot]));
            counters[slot] += 1;
        }
    });
    add_prefix(&mut xml.root, prefix);
    recolor_collision_geoms(xml.worldbody_mut(), rgba, |_| false);
    Ok(xml)
}

pub(crate) fn root_body_name(xml: &MujocoXml) -> Result<String, SceneError> {
    xml.worldbody()
        .child("body")
        .and_then(|b| b.get("name"))
        .map(str::to_string)
        .ok_or_else(|| xml.structure_error("no named root body in <worldbody>").into())
}

struct Zone {
    site: Element,
    region: SceneRegion,
}

/// LIBERO's `TargetZone` for a region on the workspace.
fn target_zone(class: &ProblemClass, key: &str, region: &crate::task::bddl::Region) -> Result<Zone, SceneError> {
    let r = region.ranges.first().ok_or_else(|| SceneError::Problem {
        bddl: PathBuf::new(),
        message: format!("region '{key}' on {} has no (:ranges ...)", class.workspace),
    })?;
    let size = [(r[2] - r[0]) / 2.0, (r[3] - r[1]) / 2.0, 0.007];
    let (cx, cy) = ((r[2] + r[0]) / 2.0, (r[3] + r[1]) / 2.0);
    let pos = match class.zone_frame {
        ZoneFrame::Local => [cx, cy, 0.02],
        ZoneFrame::Workspace { site_dz } => {
            let o = class.workspace_offset;
            [cx + o[0], cy + o[1], o[2] + site_dz]
        }
    };
    let site = Element::new("site")
        .with("name", key)
        .with("pos", fmt_vec(&pos))
        .with("quat", "1 0 0 0")
        .with("rgba", fmt_vec(&region.rgba))
        .with("size", fmt_vec(&size))
        .with("type", "box");
    Ok(Zone { site, region: SceneRegion { name: key.to_string(), parent: None, size, joints: vec![] } })
}

/// A region that is a site inside an object's own XML (`cook_region`, `heating_region`, drawers).
fn object_site_region(key: &str, file: &MujocoXml, parent: &str) -> Option<SceneRegion> {
    let outer = file.worldbody().child("body")?;
    let mut found: Option<(Vec<f64>, Vec<String>)> = None;
    // LIBERO walks the object's bodies in document order, stops at the first body with no sites
    // below it, and keeps the joints of the last body whose subtree holds the site.
    let mut bodies = Vec::new();
    outer.walk(&mut |e| {
        if e.tag == "body" && !std::ptr::eq(e, outer) {
            bodies.push(e);
        }
    });
    for part in bodies {
        let mut sites = Vec::new();
        part.walk(&mut |e| {
            if e.tag == "site" {
                sites.push(e);
            }
        });
        if sites.is_empty() {
            break;
        }
        if let Some(site) = sites.iter().find(|s| s.get("name") == Some(key)) {
            let size = site.get("size").and_then(parse_vec).unwrap_or_default();
            let joints = part
                .children
                .iter()
                .filter(|c| c.tag == "joint")
                .filter_map(|j| j.get("name").map(str::to_string))
                .collect();
            found = Some((size, joints));
        }
    }
    let (size, joints) = found?;
    let size = [
        size.first().copied().unwrap_or(0.0),
        size.get(1).copied().unwrap_or(0.0),
        size.get(2).copied().unwrap_or(0.0),
    ];
    Some(SceneRegion { name: key.to_string(), parent: Some(parent.to_string()), size, joints })
}

struct LoadedObject {
    file: MujocoXml,
    body: Element,
    info: SceneObject,
}

/// robosuite's `MujocoXMLObject` as LIBERO instantiates it (`obj_type="all"`, no duplicated
/// collision geoms; movable objects get a damped free joint, fixtures none).
fn load_object(
    data: &DataRoot,
    name: &str,
    category_name: &str,
    category: &Category,
    is_fixture: bool,
) -> Result<LoadedObject, SceneError> {
    let path = data.file(Path::new("assets").join(&category.xml))?;
    let mut file = MujocoXml::load(&path)?;
    let mut body = file
        .worldbody()
        .child("body")
        .and_then(|outer| outer.children.iter().find(|c| c.tag == "body" && c.get("name") == Some("object")))
        .cloned()
        .ok_or_else(|| file.structure_error("expected <worldbody><body><body name=\"object\">"))?;
    body.set("name", "main");
    let mut index = 0usize;
    filter_geoms(&mut body, &mut index);
    if !is_fixture {
        let damping = category.free_joint_damping.unwrap_or(0.0005);
        body.children.push(
            Element::new("joint").with("type", "free").with("damping", mjcf::py_float(damping)).with("name", "joint0"),
        );
    }
    body.children.push(
        Element::new("site")
            .with("pos", "0 0 0")
            .with("size", "0.002 0.002 0.002")
            .with("rgba", "1 0 0 0")
            .with("type", "sphere")
            .with("group", "0")
            .with("name", "default_site"),
    );
    let prefix = format!("{name}_");
    add_prefix(&mut body, &prefix);
    add_prefix(&mut file.root, &prefix);

    let mut joints = Vec::new();
    body.walk(&mut |e| {
        if e.tag == "joint"
            && let Some(n) = e.get("name")
        {
            joints.push(n.to_string());
        }
    });
    let site_pos = |site: &str| -> [f64; 3] {
        let v = file
            .worldbody()
            .child("body")
            .and_then(|b| {
                b.children.iter().find(|c| c.tag == "site" && c.get("name") == Some(&format!("{prefix}{site}")))
            })
            .and_then(|s| s.get("pos"))
            .and_then(parse_vec)
            .unwrap_or_else(|| vec![0.0; 3]);
        [v[0], v[1], v[2]]
    };
    let info = SceneObject {
        name: name.to_string(),
        category: category_name.to_string(),
        is_fixture,
        root_body: format!("{prefix}main"),
        free_joint: (!is_fixture).then(|| format!("{prefix}joint0")),
        joints,
        bottom_offset: site_pos("bottom_site"),
        top_offset: site_pos("top_site"),
        horizontal_radius: site_pos("horizontal_radius_site")[0],
        info: category.clone(),
    };
    Ok(LoadedObject { file, body, info })
}

/// Keeps geoms of groups 0 and 1 and names unnamed ones `g{i}` by their index among all geoms.
fn filter_geoms(e: &mut Element, index: &mut usize) {
    let mut kept = Vec::with_capacity(e.children.len());
    for mut c in std::mem::take(&mut e.children) {
        if c.tag == "geom" {
            let i = *index;
            *index += 1;
            if !matches!(c.get("group"), Some("0") | Some("1")) {
                continue;
            }
            if c.get("name").is_none() {
                c.set("name", format!("g{i}"));
            }
        }
        filter_geoms(&mut c, index);
        kept.push(c);
    }
    e.children = kept;
}
