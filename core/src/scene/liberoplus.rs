//! LIBERO-Plus's scenes beyond LIBERO's: its light and background problem classes (each a LIBERO
//! problem class with another scene XML, `envs/problems/*.py`) and the new objects of its layout
//! variants (`envs/objects/custom_objects.py`). Their files come from LIBERO-Plus's asset pack,
//! which is on no package registry: `LIBERO_PLUS_ASSETS` names its `assets/` folder, and paths
//! inside it are the ones LIBERO-Plus uses (`scenes/...xml`, `new_objects/...`).

use std::collections::HashMap;
use std::path::PathBuf;

use crate::data::DataRoot;
use crate::scene::objects::{Category, Registry};
use crate::scene::problem_class::{ProblemClass, problem_class};
use crate::task::bddl::Problem;

pub const ASSETS_ENV: &str = "LIBERO_PLUS_ASSETS";

/// A LIBERO-Plus problem class: the LIBERO class it extends and the scene XML it loads instead.
#[derive(Debug, Clone)]
pub struct PlusClass {
    pub base: &'static ProblemClass,
    /// Relative to LIBERO-Plus's asset folder.
    pub scene_xml: String,
    pub floor_style: Option<String>,
    pub wall_style: Option<String>,
}

/// What LIBERO-Plus's Python says about its problem classes and new objects.
#[derive(Debug, Default)]
pub struct Catalog {
    classes: HashMap<String, PlusClass>,
    /// Category → its XML relative to the asset folder.
    objects: HashMap<String, String>,
}

fn quoted_after<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    let rest = &text[text.find(key)? + key.len()..];
    let start = rest.find('"')? + 1;
    let len = rest[start..].find('"')?;
    Some(&rest[start..start + len])
}

impl Catalog {
    /// Reads the package's `problems/*.py` and `custom_objects.py` under the data root (an empty
    /// catalog where they are missing: then no LIBERO-Plus-only scene resolves).
    pub fn load(data: &DataRoot) -> Catalog {
        let dir = data.root().join(crate::task::plus::DIR);
        let mut catalog = Catalog::default();
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join("problems")).map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect()).unwrap_or_default();
        files.sort();
        for file in files {
            let Ok(text) = std::fs::read_to_string(&file) else { continue };
            catalog.add_classes(&text);
        }
        if let Ok(text) = std::fs::read_to_string(dir.join("custom_objects.py")) {
            catalog.add_objects(&text);
        }
        catalog
    }

    /// `class NAME(PARENT): ... "scene_xml": "X"`, for classes whose parent is a LIBERO class.
    fn add_classes(&mut self, text: &str) {
        for block in text.split("\nclass ").skip(1) {
            let Some((header, body)) = block.split_once("):") else { continue };
            let Some((name, parent)) = header.split_once('(') else { continue };
            let Some(base) = problem_class(&parent.trim().to_lowercase()) else { continue };
            let Some(scene_xml) = quoted_after(body, "\"scene_xml\":") else { continue };
            self.classes.insert(
                name.trim().to_lowercase(),
                PlusClass {
                    base,
                    scene_xml: scene_xml.to_string(),
                    floor_style: quoted_after(body, "\"floor_style\":").map(str::to_string),
                    wall_style: quoted_after(body, "\"wall_style\":").map(str::to_string),
                },
            );
        }
    }

    /// `name="CATEGORY"` ... `f"assets/new_objects/.../X.xml"` per object class.
    fn add_objects(&mut self, text: &str) {
        for block in text.split("\nclass ").skip(1) {
            let (Some(name), Some(xml)) = (quoted_after(block, "name="), block.find("\"assets/").map(|at| &block[at + 1..])) else { continue };
            let Some(end) = xml.find('"') else { continue };
            self.objects.entry(name.to_string()).or_insert_with(|| xml[..end].trim_start_matches("assets/").to_string());
        }
    }

    pub fn class(&self, name: &str) -> Option<&PlusClass> {
        self.classes.get(name)
    }

    pub fn object(&self, category: &str) -> Option<&str> {
        self.objects.get(category).map(String::as_str)
    }
}

/// LIBERO-Plus's asset folder, from `LIBERO_PLUS_ASSETS`.
pub fn assets_dir() -> Option<PathBuf> {
    std::env::var_os(ASSETS_ENV).filter(|v| !v.is_empty()).map(PathBuf::from)
}

/// What `problem` needs from LIBERO-Plus's asset folder that is not there: its scene XML if its
/// problem class is LIBERO-Plus's, the model of every category LIBERO does not ship. Empty for a
/// problem that needs nothing of LIBERO-Plus's assets.
pub fn missing(catalog: &Catalog, problem: &Problem, objects: &Registry) -> Vec<String> {
    let mut needed: Vec<String> = Vec::new();
    if let Some(class) = catalog.class(&problem.problem_class) {
        needed.push(class.scene_xml.clone());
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
        None => vec![format!("{} (set {ASSETS_ENV} to LIBERO-Plus's assets folder, from huggingface.co/datasets/Sylvest/LIBERO-plus assets.zip)", needed.join(", "))],
        Some(dir) => needed.into_iter().filter(|n| !dir.join(n).is_file()).map(|n| format!("{} ({ASSETS_ENV})", dir.join(n).display())).collect(),
    }
}

/// `problem` made buildable: a LIBERO-Plus problem class replaced by the LIBERO class it extends,
/// returned with its scene XML made an absolute path in the asset folder; LIBERO-Plus's new object
/// categories added to `objects` with their models in the asset folder.
pub fn resolve(catalog: &Catalog, problem: &mut Problem, objects: &mut Registry) -> Option<PlusClass> {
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
    Some(PlusClass { scene_xml: dir.join(&class.scene_xml).to_string_lossy().into_owned(), ..class })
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
        assert_eq!((class.scene_xml.as_str(), class.floor_style.as_deref()), ("scenes/kitchen_table_X.xml", Some("gray-ceramic")));
        assert!(c.class("libero_kitchen_tabletop_manipulation").is_none(), "LIBERO's own classes stay LIBERO's");
        c.add_objects("\n@register_object\nclass BagOfYeast(CustomObjects):\n    def __init__(self,\n                 name=\"bag_of_yeast\",\n                 obj_name=\"bag_of_yeast\",\n                 ):\n        custom_path = os.path.join(\n                str(absolute_path), f\"assets/new_objects/bag_of_yeast/ibvtik/usd/MJCF/ibvtik.xml\"\n            )\n");
        assert_eq!(c.object("bag_of_yeast"), Some("new_objects/bag_of_yeast/ibvtik/usd/MJCF/ibvtik.xml"));
    }
}
