//! LIBERO's object categories (`moka_pot`, `flat_stove`, ...): which asset each one loads and the
//! category facts LIBERO keeps in Python classes, read from `assets/objects.toml`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;

const OBJECTS_TOML: &str = include_str!("../../../assets/objects.toml");

#[derive(Debug, Clone, Deserialize)]
pub struct Category {
    /// Relative to LIBERO's asset tree.
    pub xml: PathBuf,
    /// Placement rotation, one uniform draw per axis, composed in order.
    pub rotation: Vec<AxisRange>,
    pub init_quat: Option<[f64; 4]>,
    /// Damping of the free joint LIBERO gives movable objects; `None` for categories that are
    /// only ever fixtures.
    pub free_joint_damping: Option<f64>,
    pub open: Option<Threshold>,
    pub close: Option<Threshold>,
    pub turnon: Option<Threshold>,
    pub turnoff: Option<Threshold>,
    #[serde(default)]
    pub visual_change_sites: Vec<String>,
}

impl Category {
    /// A movable object with LIBERO's defaults, its model at `xml` (LIBERO-Plus's
    /// `CustomObjects`; episodes start from its stored state, so no placement rotation is needed).
    pub fn custom(xml: PathBuf) -> Category {
        Category {
            xml,
            rotation: vec![],
            init_quat: None,
            free_joint_damping: Some(0.0005),
            open: None,
            close: None,
            turnon: None,
            turnoff: None,
            visual_change_sites: vec![],
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
pub struct AxisRange {
    pub axis: String,
    pub range: [f64; 2],
}

/// A joint-state test `q <op> threshold`, as the category's `is_open`/`turn_on`/... method does.
#[derive(Debug, Clone, Deserialize)]
pub struct Threshold {
    pub op: String,
    pub threshold: f64,
    /// LIBERO's `default_*_ranges`, used to sample joint values for `(:init (Open x))`.
    pub ranges: [f64; 2],
}

impl Threshold {
    pub fn holds(&self, q: f64) -> bool {
        match self.op.as_str() {
            "<" => q < self.threshold,
            "<=" => q <= self.threshold,
            ">" => q > self.threshold,
            ">=" => q >= self.threshold,
            other => unreachable!("objects.toml: unknown comparison '{other}'"),
        }
    }
}

#[derive(Debug)]
pub struct Registry {
    categories: BTreeMap<String, Category>,
}

impl Registry {
    pub fn builtin() -> Self {
        let categories: BTreeMap<String, Category> =
            toml::from_str(OBJECTS_TOML).expect("assets/objects.toml is valid");
        for (name, c) in &categories {
            for t in [&c.open, &c.close, &c.turnon, &c.turnoff].into_iter().flatten() {
                assert!(matches!(t.op.as_str(), "<" | "<=" | ">" | ">="), "objects.toml [{name}]: bad op {}", t.op);
            }
        }
        Registry { categories }
    }

    pub fn get(&self, category: &str) -> Option<&Category> {
        self.categories.get(category)
    }

    /// Adds a category LIBERO does not have (LIBERO-Plus's new objects).
    pub fn insert(&mut self, name: String, category: Category) {
        self.categories.insert(name, category);
    }
}
