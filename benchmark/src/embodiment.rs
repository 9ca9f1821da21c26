//! Robot embodiments as data: an arm, a gripper and how LIBERO places them in each arena.
//!
//! Specs live in `assets/embodiments/*.toml`; adding a robot is adding a file there.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

#[derive(Debug, thiserror::Error)]
pub enum EmbodimentError {
    #[error("unknown embodiment '{0}' (known: {1})")]
    Unknown(String, String),
    #[error("{file}: {message}")]
    Spec { file: PathBuf, message: String },
}

#[derive(Debug, Clone, Deserialize)]
pub struct EmbodimentSpec {
    pub name: String,
    pub description: String,
    pub arm: ArmSpec,
    pub gripper: GripperSpec,
    pub families: BTreeMap<String, FamilySpec>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ArmSpec {
    /// Relative to the data root.
    pub xml: PathBuf,
    pub joints: Vec<String>,
    pub actuators: Vec<String>,
    pub joint_damping: Option<Vec<f64>>,
    pub home_qpos: Vec<f64>,
    pub hand_body: String,
    pub wrist_camera: String,
}

#[derive(Debug, Clone, Deserialize)]
pub struct GripperSpec {
    pub xml: PathBuf,
    pub joints: Vec<String>,
    pub actuators: Vec<String>,
    pub home_qpos: Vec<f64>,
    pub grip_site: String,
    pub speed: f64,
    pub direction: Vec<f64>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct FamilySpec {
    pub mount: MountSpec,
    pub base: BTreeMap<String, BasePlacement>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct MountSpec {
    pub xml: PathBuf,
    pub top_offset: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
pub struct BasePlacement {
    pub offset: [f64; 3],
    pub table_length_factor: f64,
}

const BUILTIN: &[(&str, &str)] = &[
    ("panda", include_str!("../../assets/embodiments/panda.toml")),
    ("ur5e", include_str!("../../assets/embodiments/ur5e.toml")),
];

impl EmbodimentSpec {
    pub fn parse(text: &str, file: &Path) -> Result<Self, EmbodimentError> {
        let spec: EmbodimentSpec =
            toml::from_str(text).map_err(|e| EmbodimentError::Spec { file: file.to_path_buf(), message: e.message().to_string() })?;
        let bad = |message: String| Err(EmbodimentError::Spec { file: file.to_path_buf(), message });
        if spec.arm.joints.len() != spec.arm.actuators.len() || spec.arm.joints.len() != spec.arm.home_qpos.len() {
            return bad("arm.joints, arm.actuators and arm.home_qpos must have the same length".into());
        }
        if spec.gripper.actuators.len() != spec.gripper.direction.len() {
            return bad("gripper.actuators and gripper.direction must have the same length".into());
        }
        Ok(spec)
    }

    /// A built-in embodiment by name.
    pub fn builtin(name: &str) -> Result<Self, EmbodimentError> {
        let Some((_, text)) = BUILTIN.iter().find(|(n, _)| *n == name) else {
            let known = BUILTIN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ");
            return Err(EmbodimentError::Unknown(name.to_string(), known));
        };
        Self::parse(text, Path::new(&format!("assets/embodiments/{name}.toml")))
    }

    pub fn family(&self, family: &str) -> Result<&FamilySpec, EmbodimentError> {
        self.families.get(family).ok_or_else(|| EmbodimentError::Spec {
            file: PathBuf::from(format!("assets/embodiments/{}.toml", self.name)),
            message: format!("no [families.{family}] placement: this robot cannot be put in that scene"),
        })
    }
}

impl FamilySpec {
    pub fn base_xpos(&self, arena: &str, table_length: f64) -> Option<[f64; 3]> {
        let p = self.base.get(arena)?;
        Some([p.offset[0] + p.table_length_factor * table_length, p.offset[1], p.offset[2]])
    }
}
