//! The model a scene starts from: robosuite's base model, then LIBERO's arena for the problem
//! class (floor and wall styles, the table and its legs), as `BDDLBaseDomain._load_model` and
//! the arena classes build them.

use std::path::{Path, PathBuf};

use super::mjcf::{Element, MjcfError, MujocoXml, fmt_vec, recolor_collision_geoms};
use super::problem_class::{FLOOR_STYLE, WALL_STYLE};
use super::{Arena, ENVIRONMENT_COLLISION_RGBA, ProblemClass, SceneError, Styles};
use crate::data::DataRoot;

/// robosuite's `models/assets/base.xml` with the simulation timestep robosuite sets.
pub(super) fn base_model(data: &DataRoot) -> MujocoXml {
    let root = Element {
        tag: "mujoco".into(),
        attrs: vec![("model".into(), "base".into())],
        children: vec![
            Element::new("compiler")
                .with("angle", "radian")
                .with("meshdir", "meshes/")
                .with("inertiagrouprange", "0 0"),
            Element::new("option")
                .with("impratio", "20")
                .with("cone", "elliptic")
                .with("density", "1.2")
                .with("viscosity", "0.00002")
                .with("timestep", "0.002"),
            Element::new("size").with("nconmax", "5000").with("njmax", "5000"),
            Element::new("asset"),
            Element { tag: "visual".into(), attrs: vec![], children: vec![Element::new("map").with("znear", "0.001")] },
            Element::new("actuator"),
            Element::new("worldbody"),
            Element::new("equality"),
        ],
    };
    MujocoXml::from_root(root, &data.robosuite_assets().join("base.xml"))
}

/// The arena classes of `libero/envs/arenas/*.py`.
pub(super) fn build_arena(data: &DataRoot, class: &ProblemClass, styles: Styles) -> Result<MujocoXml, SceneError> {
    let scene_xml = match styles.scene_xml {
        Some(file) => file.to_path_buf(),
        None => data.file(Path::new("assets").join(class.scene_xml))?,
    };
    let mut arena = MujocoXml::load(&scene_xml)?;
    recolor_collision_geoms(arena.worldbody_mut(), ENVIRONMENT_COLLISION_RGBA, |e| e.get("name") == Some("floor"));

    if matches!(class.arena, Arena::Table | Arena::Kitchen) {
        configure_table(&mut arena, class)?;
    }
    let floor = styles.floor.unwrap_or(class.floor_style);
    let wall = styles.wall.unwrap_or(class.wall_style);
    for (texture, table, style, file) in
        [("texplane", FLOOR_STYLE, floor, styles.floor_texture), ("tex-wall", WALL_STYLE, wall, styles.wall_texture)]
    {
        if let Some(file) = file {
            if let Some(tex) = arena
                .section_mut("asset")
                .children
                .iter_mut()
                .find(|t| t.tag == "texture" && t.get("name") == Some(texture))
            {
                tex.set("file", file.to_string_lossy().into_owned());
            }
            continue;
        }
        let Some(file_name) = table.iter().find(|(s, _)| *s == style).map(|(_, f)| *f) else {
            let known = table.iter().map(|(s, _)| *s).collect::<Vec<_>>().join(", ");
            return Err(SceneError::Problem {
                bddl: PathBuf::new(),
                message: format!("unknown style '{style}' (known: {known})"),
            });
        };
        let asset = arena.section_mut("asset");
        if let Some(tex) = asset.children.iter_mut().find(|t| t.tag == "texture" && t.get("name") == Some(texture)) {
            let old = PathBuf::from(tex.get("file").unwrap_or_default());
            tex.set("file", old.with_file_name(file_name).to_string_lossy().into_owned());
        }
    }
    for (name, pos, quat) in class.cameras {
        let wb = arena.worldbody_mut();
        match wb.find_named_mut("camera", name) {
            Some(cam) => {
                cam.set("pos", fmt_vec(pos));
                cam.set("quat", fmt_vec(quat));
            }
            None => wb
                .children
                .push(Element::new("camera").with("name", *name).with("pos", fmt_vec(pos)).with("quat", fmt_vec(quat))),
        }
    }
    Ok(arena)
}

/// `TableArena.configure_location` (main and kitchen tables).
fn configure_table(arena: &mut MujocoXml, class: &ProblemClass) -> Result<(), SceneError> {
    let half: Vec<f64> = class.table_full_size.iter().map(|v| v / 2.0).collect();
    let offset = class.workspace_offset;
    let friction = if class.arena == Arena::Table { [0.6, 0.005, 0.0001] } else { [1.0, 0.005, 0.0001] };
    let center = [offset[0], offset[1], offset[2] - half[2]];
    let file = arena.file.clone();
    let wb = arena.worldbody_mut();
    if let Some(floor) = wb.children.iter_mut().find(|c| c.tag == "geom" && c.get("name") == Some("floor")) {
        floor.set("pos", "0.0 0.0 0.0");
    }
    let table = wb
        .children
        .iter_mut()
        .find(|c| c.tag == "body" && c.get("name") == Some("table"))
        .ok_or_else(|| MjcfError::Structure { file, message: "no body 'table'".into() })?;
    table.set("pos", fmt_vec(&center));
    for g in &mut table.children {
        match (g.tag.as_str(), g.get("name")) {
            ("geom", Some("table_collision")) => {
                g.set("size", fmt_vec(&half));
                g.set("friction", fmt_vec(&friction));
            }
            ("geom", Some("table_visual")) => g.set("size", fmt_vec(&half)),
            ("site", Some("table_top")) => g.set("pos", fmt_vec(&[0.0, 0.0, half[2]])),
            ("geom", Some(leg)) if leg.starts_with("table_leg") => {
                let k: usize = leg["table_leg".len()..leg.len() - "_visual".len()].parse().unwrap_or(1);
                let (dx, dy) = [(0.1, 0.1), (-0.1, 0.1), (-0.1, -0.1), (0.1, -0.1)][k - 1];
                let along = |h: f64, d: f64| if h > (d * 2.0_f64).abs() { d.signum() * h - d } else { 0.0 };
                let z = (offset[2] - half[2]) / 2.0;
                g.set("pos", fmt_vec(&[along(half[0], dx), along(half[1], dy), -z]));
                g.set("size", fmt_vec(&[0.025, z]));
            }
            _ => {}
        }
    }
    Ok(())
}
