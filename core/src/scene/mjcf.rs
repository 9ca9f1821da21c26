//! A small mutable MJCF tree and the composition rules robosuite applies when it builds a scene:
//! inlining default classes, absolute asset paths, name prefixes, and merging models.
//!
//! LIBERO builds every scene by editing XML with robosuite's `MujocoXML` helpers; reproducing
//! those edits (not just their intent) is what makes our compiled models match LIBERO's.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum MjcfError {
    #[error("cannot read MJCF {file}: {source}")]
    Io { file: PathBuf, source: std::io::Error },
    #[error("{file}: invalid XML: {message}")]
    Parse { file: PathBuf, message: String },
    #[error("{file}: {message}")]
    Structure { file: PathBuf, message: String },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    pub tag: String,
    pub attrs: Vec<(String, String)>,
    pub children: Vec<Element>,
}

impl Element {
    pub fn new(tag: &str) -> Self {
        Element { tag: tag.to_string(), attrs: Vec::new(), children: Vec::new() }
    }

    pub fn with(mut self, key: &str, value: impl Into<String>) -> Self {
        self.set(key, value);
        self
    }

    pub fn get(&self, key: &str) -> Option<&str> {
        self.attrs.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    pub fn set(&mut self, key: &str, value: impl Into<String>) {
        let value = value.into();
        match self.attrs.iter_mut().find(|(k, _)| k == key) {
            Some(slot) => slot.1 = value,
            None => self.attrs.push((key.to_string(), value)),
        }
    }

    pub fn remove(&mut self, key: &str) -> Option<String> {
        let i = self.attrs.iter().position(|(k, _)| k == key)?;
        Some(self.attrs.remove(i).1)
    }

    pub fn child(&self, tag: &str) -> Option<&Element> {
        self.children.iter().find(|c| c.tag == tag)
    }

    pub fn child_mut(&mut self, tag: &str) -> Option<&mut Element> {
        self.children.iter_mut().find(|c| c.tag == tag)
    }

    /// The child `<tag>`, created at the end if missing (robosuite's `create_default_element`).
    pub fn ensure_child(&mut self, tag: &str) -> &mut Element {
        if let Some(i) = self.children.iter().position(|c| c.tag == tag) {
            return &mut self.children[i];
        }
        self.children.push(Element::new(tag));
        self.children.last_mut().unwrap()
    }

    /// Depth-first search (document order) for `<tag name="name">`.
    pub fn find_named(&self, tag: &str, name: &str) -> Option<&Element> {
        if self.tag == tag && self.get("name") == Some(name) {
            return Some(self);
        }
        self.children.iter().find_map(|c| c.find_named(tag, name))
    }

    pub fn find_named_mut(&mut self, tag: &str, name: &str) -> Option<&mut Element> {
        if self.tag == tag && self.get("name") == Some(name) {
            return Some(self);
        }
        self.children.iter_mut().find_map(|c| c.find_named_mut(tag, name))
    }

    /// Visits this element and every descendant, in document order.
    pub fn walk<'a>(&'a self, f: &mut impl FnMut(&'a Element)) {
        f(self);
        for c in &self.children {
            c.walk(f);
        }
    }

    pub fn walk_mut(&mut self, f: &mut impl FnMut(&mut Element)) {
        f(self);
        for c in &mut self.children {
            c.walk_mut(f);
        }
    }

    pub fn parse(text: &str, file: &Path) -> Result<Element, MjcfError> {
        let doc = roxmltree::Document::parse(text)
            .map_err(|e| MjcfError::Parse { file: file.to_path_buf(), message: e.to_string() })?;
        fn convert(node: roxmltree::Node) -> Element {
            Element {
                tag: node.tag_name().name().to_string(),
                attrs: node.attributes().map(|a| (a.name().to_string(), a.value().to_string())).collect(),
                children: node.children().filter(|c| c.is_element()).map(convert).collect(),
            }
        }
        Ok(convert(doc.root_element()))
    }

    pub fn to_xml(&self) -> String {
        let mut out = String::new();
        self.write(&mut out, 0);
        out
    }

    fn write(&self, out: &mut String, depth: usize) {
        let indent = "  ".repeat(depth);
        let _ = write!(out, "{indent}<{}", self.tag);
        for (k, v) in &self.attrs {
            let _ = write!(out, " {k}=\"{}\"", escape(v));
        }
        if self.children.is_empty() {
            out.push_str("/>\n");
        } else {
            out.push_str(">\n");
            for c in &self.children {
                c.write(out, depth + 1);
            }
            let _ = writeln!(out, "{indent}</{}>", self.tag);
        }
    }
}

fn escape(v: &str) -> String {
    v.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Attributes that hold names, which robosuite prefixes (`mjcf_utils.MUJOCO_NAMED_ATTRIBUTES`).
const NAMED_ATTRIBUTES: &[&str] = &[
    "class",
    "childclass",
    "name",
    "objname",
    "material",
    "texture",
    "joint",
    "joint1",
    "joint2",
    "jointinparent",
    "geom",
    "geom1",
    "geom2",
    "mesh",
    "fixed",
    "actuator",
    "tendon",
    "tendon1",
    "tendon2",
    "slidesite",
    "cranksite",
    "body",
    "body1",
    "body2",
    "hfield",
    "target",
    "prefix",
    "site",
];

/// A loaded MJCF file, edited the way robosuite's `MujocoXML.__init__` edits it.
#[derive(Debug, Clone)]
pub struct MujocoXml {
    pub file: PathBuf,
    pub root: Element,
}

/// The sections robosuite merges from one model into another, in its order.
const MERGED_SECTIONS: &[&str] = &["actuator", "sensor", "tendon", "equality", "contact"];

impl MujocoXml {
    pub fn load(file: &Path) -> Result<Self, MjcfError> {
        let text =
            std::fs::read_to_string(file).map_err(|source| MjcfError::Io { file: file.to_path_buf(), source })?;
        let root = Element::parse(&text, file)?;
        Ok(Self::from_root(root, file))
    }

    /// Applies robosuite's load-time edits: standard sections exist, default classes are inlined
    /// and then dropped (including class-less defaults, which robosuite discards), and asset
    /// `file` paths become absolute.
    pub fn from_root(mut root: Element, file: &Path) -> Self {
        for tag in ["worldbody", "actuator", "sensor", "asset", "tendon", "equality", "contact"] {
            root.ensure_child(tag);
        }
        let default = root.ensure_child("default").clone();
        let classes: Vec<(Option<String>, Vec<Element>)> =
            default.children.iter().map(|cls| (cls.get("class").map(str::to_string), cls.children.clone())).collect();
        root.walk_mut(&mut |e| {
            if let Some(cls) = e.remove("class") {
                let Some((_, defaults)) = classes.iter().find(|(name, _)| name.as_deref() == Some(cls.as_str())) else {
                    return;
                };
                if let Some(d) = defaults.iter().find(|d| d.tag == e.tag) {
                    for (k, v) in &d.attrs {
                        if e.get(k).is_none() {
                            e.set(k, v.clone());
                        }
                    }
                }
            }
        });
        root.children.retain(|c| c.tag != "default");
        let folder = file.parent().map(Path::to_path_buf).unwrap_or_default();
        let asset = root.ensure_child("asset");
        for node in &mut asset.children {
            if let Some(f) = node.get("file") {
                node.set("file", folder.join(f).to_string_lossy().into_owned());
            }
        }
        MujocoXml { file: file.to_path_buf(), root }
    }

    pub fn section(&self, tag: &str) -> &Element {
        self.root.child(tag).expect("sections are created at load")
    }

    pub fn section_mut(&mut self, tag: &str) -> &mut Element {
        self.root.ensure_child(tag)
    }

    pub fn worldbody(&self) -> &Element {
        self.section("worldbody")
    }

    pub fn worldbody_mut(&mut self) -> &mut Element {
        self.section_mut("worldbody")
    }

    pub fn structure_error(&self, message: impl Into<String>) -> MjcfError {
        MjcfError::Structure { file: self.file.clone(), message: message.into() }
    }

    /// robosuite's `merge_assets`: add each asset whose (tag, name) is not there yet.
    pub fn merge_assets(&mut self, assets: &Element) {
        let mine = self.section_mut("asset");
        for a in &assets.children {
            let exists = mine.children.iter().any(|m| m.tag == a.tag && m.get("name") == a.get("name"));
            if !exists {
                mine.children.push(a.clone());
            }
        }
    }

    /// robosuite's `MujocoXML.merge`: bodies of `other`'s worldbody go under `into_body` (or the
    /// worldbody), then assets, actuators, sensors, tendons, equalities and contacts.
    pub fn merge(&mut self, other: &MujocoXml, into_body: Option<&str>) -> Result<(), MjcfError> {
        let target = match into_body {
            None => self.worldbody_mut(),
            Some(name) => {
                let file = self.file.clone();
                self.worldbody_mut().find_named_mut("body", name).ok_or_else(|| MjcfError::Structure {
                    file,
                    message: format!("no body named '{name}' to merge into"),
                })?
            }
        };
        target.children.extend(other.worldbody().children.iter().cloned());
        self.merge_assets(other.section("asset"));
        for tag in MERGED_SECTIONS {
            let items = other.section(tag).children.clone();
            self.section_mut(tag).children.extend(items);
        }
        Ok(())
    }
}

/// robosuite's `add_prefix`: prefix every name-holding attribute not already prefixed.
pub fn add_prefix(root: &mut Element, prefix: &str) {
    root.walk_mut(&mut |e| {
        for (k, v) in &mut e.attrs {
            if NAMED_ATTRIBUTES.contains(&k.as_str()) && !v.starts_with(prefix) {
                v.insert_str(0, prefix);
            }
        }
    });
}

/// robosuite's `recolor_collision_geoms`: group-0 geoms get a flat colour and lose their material.
pub fn recolor_collision_geoms(root: &mut Element, rgba: &str, exclude: impl Fn(&Element) -> bool) {
    root.walk_mut(&mut |e| {
        if e.tag == "geom" && matches!(e.get("group"), None | Some("0")) && !exclude(e) {
            e.set("rgba", rgba);
            e.remove("material");
        }
    });
}

/// Formats numbers the way robosuite's `array_to_string` does (Python `str` of floats).
pub fn fmt_vec(values: &[f64]) -> String {
    values.iter().map(|v| py_float(*v)).collect::<Vec<_>>().join(" ")
}

/// Python's `str(float)`: shortest round-trip digits, always with a decimal point.
pub fn py_float(v: f64) -> String {
    if v == 0.0 {
        return if v.is_sign_negative() { "-0.0".into() } else { "0.0".into() };
    }
    let abs = v.abs();
    if (1e-4..1e16).contains(&abs) {
        let s = format!("{v}");
        if s.contains('.') { s } else { format!("{s}.0") }
    } else {
        let s = format!("{v:e}");
        let (mant, exp) = s.split_once('e').unwrap();
        let exp: i32 = exp.parse().unwrap();
        format!("{mant}e{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs())
    }
}

pub fn parse_vec(s: &str) -> Option<Vec<f64>> {
    s.split_whitespace().map(|t| t.parse().ok()).collect()
}

/// LIBERO-PRO 2.0's `apply_precompile_geometry` on one object: every position below and at its
/// root body, every geom's size, with `sites` every site's size, and its meshes' scales, by
/// `factors` per axis (`_scale_xml_vector`: a one-value attribute by their geometric mean).
pub fn scale(body: &mut Element, assets: &mut Element, factors: [f64; 3], sites: bool) {
    let scaled = |raw: &str| -> Option<String> {
        let v = parse_vec(raw)?;
        let f: Vec<f64> = if v.len() == 1 { vec![factors.iter().product::<f64>().cbrt()] } else { factors.to_vec() };
        Some(fmt_vec(&v.iter().zip(f).map(|(x, k)| x * k).collect::<Vec<_>>()))
    };
    let apply = |e: &mut Element, key: &str| {
        if let Some(v) = e.get(key).and_then(&scaled) {
            e.set(key, v);
        }
    };
    body.walk_mut(&mut |e| {
        apply(e, "pos");
        if e.tag == "geom" || (sites && e.tag == "site") {
            apply(e, "size");
        }
    });
    assets.walk_mut(&mut |e| {
        if e.tag == "mesh" {
            let v = scaled(e.get("scale").unwrap_or("1 1 1")).expect("a mesh scale is three numbers");
            e.set("scale", v);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_object_scales_per_axis_and_a_one_value_size_by_the_mean() {
        let mut body = Element::new("body").with("pos", "0 0 0.1");
        body.children.push(Element::new("geom").with("pos", "0.1 0.1 0.1").with("size", "0.02").with("type", "sphere"));
        body.children.push(Element::new("site").with("pos", "0 0 0").with("size", "0.1 0.2 0.3"));
        let mut assets = Element::new("asset");
        assets.children.push(Element::new("mesh").with("name", "m"));
        scale(&mut body, &mut assets, [2.0, 0.5, 1.0], true);
        assert_eq!(body.get("pos"), Some("0.0 0.0 0.1"));
        assert_eq!(body.children[0].get("pos"), Some("0.2 0.05 0.1"));
        assert_eq!(body.children[0].get("size"), Some("0.02"), "(2 × 0.5 × 1)^(1/3) = 1");
        assert_eq!(body.children[1].get("size"), Some("0.2 0.1 0.3"));
        assert_eq!(assets.children[0].get("scale"), Some("2.0 0.5 1.0"));
    }

    #[test]
    fn defaults_are_inlined_and_dropped() {
        let xml = r#"<mujoco><default><default class="a"><geom rgba="1 0 0 1" size="1"/></default></default>
            <worldbody><body name="b"><geom class="a" size="2"/></body></worldbody></mujoco>"#;
        let m = MujocoXml::from_root(Element::parse(xml, Path::new("x.xml")).unwrap(), Path::new("/tmp/x.xml"));
        let g = &m.worldbody().children[0].children[0];
        assert_eq!(g.get("size"), Some("2"));
        assert_eq!(g.get("rgba"), Some("1 0 0 1"));
        assert_eq!(g.get("class"), None);
        assert!(m.root.child("default").is_none());
    }

    #[test]
    fn prefix_skips_already_prefixed_names() {
        let mut e = Element::new("geom").with("name", "robot0_g").with("mesh", "link0").with("pos", "0 0 0");
        add_prefix(&mut e, "robot0_");
        assert_eq!(e.get("name"), Some("robot0_g"));
        assert_eq!(e.get("mesh"), Some("robot0_link0"));
        assert_eq!(e.get("pos"), Some("0 0 0"));
    }

    #[test]
    fn floats_print_like_python() {
        assert_eq!(py_float(0.9), "0.9");
        assert_eq!(py_float(1.0), "1.0");
        assert_eq!(py_float(-0.66), "-0.66");
        assert_eq!(py_float(1e-5), "1e-05");
        assert_eq!(fmt_vec(&[0.0, -0.0, 0.875]), "0.0 -0.0 0.875");
    }
}
