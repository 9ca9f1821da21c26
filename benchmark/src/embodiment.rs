//! Robot embodiments as data: an arm, a gripper and how LIBERO places them in each arena.
//!
//! Specs live in `assets/embodiments/*.toml` (or a folder named by `LIBERO_INTEGRAL_EMBODIMENTS`);
//! adding a robot is adding a file.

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
    /// The 7 gripper keypoints of visual tracks.
    #[serde(default)]
    pub keypoints: Vec<Keypoint>,
}

/// A point fixed on a body of the arm or the gripper.
#[derive(Debug, Clone, Deserialize)]
pub struct Keypoint {
    pub name: String,
    /// `arm` or `gripper`: which model the body belongs to (and so its name prefix).
    pub part: String,
    pub body: String,
    pub offset: [f64; 3],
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

/// Where embodiment specs are found: the project's `assets/embodiments/`, and any folders in
/// `LIBERO_INTEGRAL_EMBODIMENTS` (colon-separated), so a new robot is a new file, not new code.
pub const EMBODIMENTS_ENV: &str = "LIBERO_INTEGRAL_EMBODIMENTS";

fn spec_dirs() -> Vec<PathBuf> {
    let mut dirs = vec![PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/embodiments"))];
    if let Some(extra) = std::env::var_os(EMBODIMENTS_ENV) {
        dirs.extend(std::env::split_paths(&extra));
    }
    dirs
}

/// Names of every embodiment with a spec file.
pub fn available() -> Vec<String> {
    let mut names: Vec<String> = spec_dirs()
        .iter()
        .filter_map(|d| std::fs::read_dir(d).ok())
        .flatten()
        .filter_map(|e| {
            let p = e.ok()?.path();
            if p.extension()? != "toml" {
                return None;
            }
            Some(p.file_stem()?.to_string_lossy().into_owned())
        })
        .collect();
    names.sort();
    names.dedup();
    names
}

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
        if let Some(k) = spec.keypoints.iter().find(|k| k.part != "arm" && k.part != "gripper") {
            return bad(format!("keypoint '{}': part must be \"arm\" or \"gripper\"", k.name));
        }
        if spec.gripper.joints.len() != spec.gripper.home_qpos.len() {
            return bad("gripper.joints and gripper.home_qpos must have the same length".into());
        }
        Ok(spec)
    }

    /// The embodiment `name` from its spec file (later folders override earlier ones).
    pub fn builtin(name: &str) -> Result<Self, EmbodimentError> {
        let file = spec_dirs().into_iter().rev().map(|d| d.join(format!("{name}.toml"))).find(|f| f.is_file());
        let Some(file) = file else {
            return Err(EmbodimentError::Unknown(name.to_string(), available().join(", ")));
        };
        let text = std::fs::read_to_string(&file).map_err(|e| EmbodimentError::Spec { file: file.clone(), message: e.to_string() })?;
        Self::parse(&text, &file)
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
