//! LIBERO-Plus's scenes beyond LIBERO's: its light and background problem classes (each a LIBERO
//! problem class with another scene XML, `envs/problems/*.py`) and the new objects of its layout
//! variants (`envs/objects/custom_objects.py`). Their files come from LIBERO-Plus's asset pack,
//! which is on no package registry: `LIBERO_PLUS_ASSETS` names its `assets/` folder, and paths
//! inside it are the ones LIBERO-Plus uses (`scenes/...xml`, `new_objects/...`).

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use crate::data::DataRoot;
use crate::scene::objects::{Category, Registry};
use crate::scene::problem_class::{FLOOR_STYLE, ProblemClass, WALL_STYLE, problem_class};
use crate::task::bddl::Problem;

pub const ASSETS_ENV: &str = "LIBERO_PLUS_ASSETS";

/// A LIBERO-Plus problem class: the LIBERO class it extends, the scene XML it loads instead (if
/// any) and its floor and wall styles.
#[derive(Debug, Clone)]
pub struct PlusClass {
    pub base: &'static ProblemClass,
    /// Relative to LIBERO-Plus's asset folder.
    pub scene_xml: Option<String>,
    pub floor_style: Option<String>,
    pub wall_style: Option<String>,
}

/// A LIBERO-Plus class resolved against the asset folder: what `scene::assemble` takes instead of
/// the LIBERO class's scene XML and styles.
#[derive(Debug, Clone, Default)]
pub struct Resolved {
    pub scene_xml: Option<PathBuf>,
    /// LIBERO styles by name; styles LIBERO lacks as LIBERO-Plus's texture files.
    pub floor_style: Option<String>,
    pub wall_style: Option<String>,
    pub floor_texture: Option<PathBuf>,
    pub wall_texture: Option<PathBuf>,
}

/// What LIBERO-Plus's Python says about its problem classes, styles and new objects.
#[derive(Debug, Default)]
pub struct Catalog {
    classes: HashMap<String, PlusClass>,
    /// Category → its XML relative to the asset folder.
    objects: HashMap<String, String>,
    /// `arenas/style.py`: style name → texture file, for floors and walls.
    floors: HashMap<String, String>,
    walls: HashMap<String, String>,
}

/// The `"key": "value"` pairs of the Python dict `name = { ... }`.
fn python_dict(text: &str, name: &str) -> HashMap<String, String> {
    let Some(start) = text.find(&format!("{name} = {{")) else { return HashMap::new() };
    let body = &text[start..];
    let body = &body[..body.find('}').unwrap_or(body.len())];
    body.lines()
        .filter_map(|l| {
            let mut q = l.split('"');
            let (_, k, sep, v) = (q.next()?, q.next()?, q.next()?, q.next()?);
            sep.trim().starts_with(':').then(|| (k.to_string(), v.to_string()))
        })
        .collect()
}

fn quoted_after<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    let rest = &text[text.find(key)? + key.len()..];
    let start = rest.find('"')? + 1;
    let len = rest[start..].find('"')?;
    Some(&rest[start..start + len])
}

impl Catalog {
    /// The data root's catalog, read once per process: its Python is some 8 MB, and both the
    /// availability check and the scene build of every LIBERO-Plus-only task consult it.
    pub fn shared(data: &DataRoot) -> Arc<Catalog> {
        static CATALOGS: Mutex<BTreeMap<PathBuf, Arc<Catalog>>> = Mutex::new(BTreeMap::new());
        let mut catalogs = CATALOGS.lock().unwrap_or_else(|e| e.into_inner());
        catalogs.entry(data.root().to_path_buf()).or_insert_with(|| Arc::new(Catalog::load(data))).clone()
    }

    /// Reads the package's `problems/*.py`, `custom_objects.py` and `style.py` under the data root
    /// (an empty catalog where they are missing: then no LIBERO-Plus-only scene resolves).
    fn load(data: &DataRoot) -> Catalog {
        let dir = data.root().join(crate::task::plus::DIR);
        let mut catalog = Catalog::default();
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join("problems"))
            .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
            .unwrap_or_default();
        files.sort();
        for file in files {
            let Ok(text) = std::fs::read_to_string(&file) else { continue };
            catalog.add_classes(&text);
        }
        if let Ok(text) = std::fs::read_to_string(dir.join("custom_objects.py")) {
            catalog.add_objects(&text);
        }
        if let Ok(text) = std::fs::read_to_string(dir.join("style.py")) {
            catalog.floors = python_dict(&text, "FLOOR_STYLE");
            catalog.walls = python_dict(&text, "WALL_STYLE");
        }
        catalog
    }

    /// The texture a style that LIBERO lacks names, relative to the asset folder.
    fn texture(&self, style: &str, floor: bool) -> Option<String> {
        let (libero, plus) = if floor { (FLOOR_STYLE, &self.floors) } else { (WALL_STYLE, &self.walls) };
        if libero.iter().any(|(s, _)| *s == style) {
            return None;
        }
        plus.get(style).map(|f| format!("textures/{f}"))
    }

    /// `class NAME(PARENT): ... "scene_xml": "X"`, `"floor_style": ...` for classes whose parent
    /// is a LIBERO class.
    fn add_classes(&mut self, text: &str) {
        for block in text.split("\nclass ").skip(1) {
            let Some((header, body)) = block.split_once("):") else { continue };
            let Some((name, parent)) = header.split_once('(') else { continue };
            let Some(base) = problem_class(&parent.trim().to_lowercase()) else { continue };
            let scene_xml = quoted_after(body, "\"scene_xml\":").map(str::to_string);
            self.classes.insert(
                name.trim().to_lowercase(),
                PlusClass {
                    base,
                    scene_xml,
                    floor_style: quoted_after(body, "\"floor_style\":").map(str::to_string),
                    wall_style: quoted_after(body, "\"wall_style\":").map(str::to_string),
                },
            );
        }
    }

    /// `name="CATEGORY"` ... `f"assets/new_objects/.../X.xml"` per object class.
    fn add_objects(&mut self, text: &str) {
        for block in text.split("\nclass ").skip(1) {
            let (Some(name), Some(xml)) =
                (quoted_after(block, "name="), block.find("\"assets/").map(|at| &block[at + 1..]))
            else {
                continue;
            };
            let Some(end) = xml.find('"') else { continue };
            self.objects
                .entry(name.to_string())
                .or_insert_with(|| xml[..end].trim_start_matches("assets/").to_string());
        }
    }

    pub fn class(&self, name: &str) -> Option<&PlusClass> {
        self.classes.get(name)
    }

    pub fn object(&self, category: &str) -> Option<&str> {
        self.objects.get(category).map(String::as_str)
    }
}

/// LIBERO-Plus's asset folder, from `LIBERO_PLUS_ASSETS`, made absolute (the scene XML names its
/// textures relative to itself, so paths written into it must not depend on the working folder).
pub fn assets_dir() -> Option<PathBuf> {
    std::env::var_os(ASSETS_ENV)
        .filter(|v| !v.is_empty())
        .map(|v| std::path::absolute(&v).unwrap_or_else(|_| PathBuf::from(v)))
}

/// What `problem` needs from LIBERO-Plus's asset folder that is not there: its scene XML if its
/// problem class is LIBERO-Plus's, the model of every category LIBERO does not ship. Empty for a
/// problem that needs nothing of LIBERO-Plus's assets.
pub fn missing(catalog: &Catalog, problem: &Problem, objects: &Registry) -> Vec<String> {
    let mut needed: Vec<String> = Vec::new();
    if let Some(class) = catalog.class(&problem.problem_class) {
        needed.extend(class.scene_xml.clone());
        needed.extend(class.floor_style.as_deref().and_then(|s| catalog.texture(s, true)));
        needed.extend(class.wall_style.as_deref().and_then(|s| catalog.texture(s, false)));
    }
    for inst in problem.objects.iter().chain(&problem.fixtures) {
        if objects.get(&inst.category).is_none()
            && let Some(xml) = catalog.object(&inst.category)
            && !needed.iter().any(|n| n == xml)
        {
            needed.push(xml.to_string());
        }
    }
    if needed.is_empty() {
        return vec![];
    }
    match assets_dir() {
        None => vec![format!(
            "{} (set {ASSETS_ENV} to LIBERO-Plus's assets folder, from huggingface.co/datasets/Sylvest/LIBERO-plus assets.zip)",
            needed.join(", ")
        )],
        Some(dir) => needed
            .into_iter()
            .filter(|n| !dir.join(n).is_file())
            .map(|n| format!("{} ({ASSETS_ENV})", dir.join(n).display()))
            .collect(),
    }
}

/// `problem` made buildable: a LIBERO-Plus problem class replaced by the LIBERO class it extends,
/// returned with its scene XML and the textures of styles LIBERO lacks in the asset folder;
/// LIBERO-Plus's new object categories added to `objects` with their models there.
pub fn resolve(catalog: &Catalog, problem: &mut Problem, objects: &mut Registry) -> Option<Resolved> {
    let dir = assets_dir().unwrap_or_default();
    for inst in problem.objects.iter().chain(&problem.fixtures) {
        if objects.get(&inst.category).is_none()
            && let Some(xml) = catalog.object(&inst.category)
        {
            objects.insert(inst.category.clone(), Category::custom(dir.join(xml)));
        }
    }
    let class = catalog.class(&problem.problem_class)?.clone();
    problem.problem_class = class.base.name.to_string();
    // A style is LIBERO's (kept by name) or LIBERO-Plus's (its texture file).
    let split = |s: Option<String>, floor: bool| match s.as_deref().and_then(|s| catalog.texture(s, floor)) {
        Some(texture) => (None, Some(dir.join(texture))),
        None => (s, None),
    };
    let (floor_style, floor_texture) = split(class.floor_style, true);
    let (wall_style, wall_texture) = split(class.wall_style, false);
    Some(Resolved {
        scene_xml: class.scene_xml.map(|x| dir.join(x)),
        floor_style,
        wall_style,
        floor_texture,
        wall_texture,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_and_objects_parse_from_the_python() {
        let mut c = Catalog::default();
        c.add_classes(
            "\nclass Libero_Kitchen_Tabletop_Manipulation(BDDLBaseDomain):\n    x\n@register_problem\n\nclass Libero_Kitchen_Tabletop_Manipulation_liv_table_X(Libero_Kitchen_Tabletop_Manipulation):\n    def __init__(self, a, *args, **kwargs):\n        if True:\n            kwargs.update({\"scene_xml\": \"scenes/kitchen_table_X.xml\"})\n            kwargs.update({\"scene_properties\": {\"floor_style\": \"gray-ceramic\", \"wall_style\": \"yellow-linen\"}})\n",
        );
        let class = c.class("libero_kitchen_tabletop_manipulation_liv_table_x").unwrap();
        assert_eq!(class.base.name, "libero_kitchen_tabletop_manipulation");
        assert_eq!(
            (class.scene_xml.as_deref(), class.floor_style.as_deref()),
            (Some("scenes/kitchen_table_X.xml"), Some("gray-ceramic"))
        );
        c.floors = python_dict(
            "FLOOR_STYLE = {\n    \"dark\": \"dark_floor_texture.png\",\n\"CarbonFiber001_COL_6K\": \"CarbonFiber001_COL_6K.png\",\n}\nWALL_STYLE = {\n}",
            "FLOOR_STYLE",
        );
        assert_eq!(c.texture("CarbonFiber001_COL_6K", true).as_deref(), Some("textures/CarbonFiber001_COL_6K.png"));
        assert_eq!(c.texture("gray-ceramic", true), None, "LIBERO's own styles stay LIBERO's");
        assert!(c.class("libero_kitchen_tabletop_manipulation").is_none(), "LIBERO's own classes stay LIBERO's");
        c.add_objects("\n@register_object\nclass BagOfYeast(CustomObjects):\n    def __init__(self,\n                 name=\"bag_of_yeast\",\n                 obj_name=\"bag_of_yeast\",\n                 ):\n        custom_path = os.path.join(\n                str(absolute_path), f\"assets/new_objects/bag_of_yeast/ibvtik/usd/MJCF/ibvtik.xml\"\n            )\n");
        assert_eq!(c.object("bag_of_yeast"), Some("new_objects/bag_of_yeast/ibvtik/usd/MJCF/ibvtik.xml"));
    }
}
