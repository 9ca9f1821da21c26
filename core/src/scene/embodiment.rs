//! Robot embodiments as data, composed the way robosuite composes a robot from an arm, a gripper
//! and a mount: an embodiment file (`assets/embodiments/NAME.toml`, or a folder named by
//! `LIBERO_INTEGRAL_EMBODIMENTS`) holds the arm and its keypoints and names a gripper
//! (`assets/grippers/NAME.toml`: the gripper and its keypoints) and a set of mounts
//! (`assets/mounts/NAME.toml`: the pedestal and base placement per arena). Adding a robot with a
//! gripper already described is adding one file that lists only its arm.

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

/// An embodiment as composed from its files.
#[derive(Debug, Clone)]
pub struct EmbodimentSpec {
    pub name: String,
    pub description: String,
    pub arm: ArmSpec,
    pub gripper: GripperSpec,
    pub families: BTreeMap<String, FamilySpec>,
    /// The 7 keypoints of visual tracks: the arm's, then the gripper's.
    pub keypoints: Vec<Keypoint>,
}

/// A point fixed on a body of the arm or the gripper.
#[derive(Debug, Clone)]
pub struct Keypoint {
    pub name: String,
    /// `arm` or `gripper`: which model the body belongs to (and so its name prefix).
    pub part: String,
    pub body: String,
    pub offset: [f64; 3],
}

/// A keypoint as a file writes it; the file says whose body it is on.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct KeypointFile {
    name: String,
    body: String,
    offset: [f64; 3],
}

impl KeypointFile {
    fn on(self, part: &str) -> Keypoint {
        Keypoint { name: self.name, part: part.to_string(), body: self.body, offset: self.offset }
    }
}

/// `assets/embodiments/NAME.toml`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EmbodimentFile {
    name: String,
    description: String,
    /// A file of `assets/grippers/`.
    gripper: String,
    /// A file of `assets/mounts/`.
    mounts: String,
    arm: ArmSpec,
    #[serde(default)]
    keypoints: Vec<KeypointFile>,
}

/// `assets/grippers/NAME.toml`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GripperFile {
    #[allow(dead_code)]
    name: String,
    #[allow(dead_code)]
    description: String,
    gripper: GripperSpec,
    #[serde(default)]
    keypoints: Vec<KeypointFile>,
}

/// `assets/mounts/NAME.toml`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MountsFile {
    #[allow(dead_code)]
    name: String,
    families: BTreeMap<String, FamilySpec>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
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
#[serde(deny_unknown_fields)]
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

const ASSETS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets");

fn spec_dirs() -> Vec<PathBuf> {
    let mut dirs = vec![PathBuf::from(ASSETS).join("embodiments")];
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

/// Reads and parses a TOML file.
fn read<T: serde::de::DeserializeOwned>(file: &Path) -> Result<T, EmbodimentError> {
    let text = std::fs::read_to_string(file)
        .map_err(|e| EmbodimentError::Spec { file: file.to_path_buf(), message: e.to_string() })?;
    toml::from_str(&text)
        .map_err(|e| EmbodimentError::Spec { file: file.to_path_buf(), message: e.message().to_string() })
}

/// `KIND/NAME.toml` (`grippers`, `mounts`) in the project's assets or next to an extra
/// embodiment folder (later folders override earlier ones).
fn part_file(kind: &str, name: &str, from: &Path) -> Result<PathBuf, EmbodimentError> {
    let mut dirs = vec![PathBuf::from(ASSETS).join(kind)];
    dirs.extend(spec_dirs().iter().skip(1).map(|d| d.join(kind)));
    dirs.into_iter().rev().map(|d| d.join(format!("{name}.toml"))).find(|f| f.is_file()).ok_or_else(|| {
        EmbodimentError::Spec {
            file: from.to_path_buf(),
            message: format!(
                "no {kind} file '{name}.toml' (in assets/{kind}/ or a {kind}/ folder beside {EMBODIMENTS_ENV}'s)"
            ),
        }
    })
}

impl EmbodimentSpec {
    /// Composes the embodiment of `file`: its arm, the gripper and mounts it names.
    pub fn load(file: &Path) -> Result<Self, EmbodimentError> {
        let e: EmbodimentFile = read(file)?;
        let gripper: GripperFile = read(&part_file("grippers", &e.gripper, file)?)?;
        let mounts: MountsFile = read(&part_file("mounts", &e.mounts, file)?)?;
        let keypoints = e
            .keypoints
            .into_iter()
            .map(|k| k.on("arm"))
            .chain(gripper.keypoints.into_iter().map(|k| k.on("gripper")))
            .collect();
        let spec = EmbodimentSpec {
            name: e.name,
            description: e.description,
            arm: e.arm,
            gripper: gripper.gripper,
            families: mounts.families,
            keypoints,
        };
        spec.check(file)?;
        Ok(spec)
    }

    fn check(&self, file: &Path) -> Result<(), EmbodimentError> {
        let bad = |message: &str| Err(EmbodimentError::Spec { file: file.to_path_buf(), message: message.to_string() });
        if self.arm.joints.len() != self.arm.actuators.len() || self.arm.joints.len() != self.arm.home_qpos.len() {
            return bad("arm.joints, arm.actuators and arm.home_qpos must have the same length");
        }
        if self.gripper.actuators.len() != self.gripper.direction.len() {
            return bad("gripper.actuators and gripper.direction must have the same length");
        }
        if self.gripper.joints.len() != self.gripper.home_qpos.len() {
            return bad("gripper.joints and gripper.home_qpos must have the same length");
        }
        Ok(())
    }

    /// The embodiment `name` from its spec file (later folders override earlier ones).
    pub fn builtin(name: &str) -> Result<Self, EmbodimentError> {
        let file = spec_dirs().into_iter().rev().map(|d| d.join(format!("{name}.toml"))).find(|f| f.is_file());
        let Some(file) = file else {
            return Err(EmbodimentError::Unknown(name.to_string(), available().join(", ")));
        };
        Self::load(&file)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robots_are_composed_from_arm_gripper_and_mount_files() {
        let (ur5e, iiwa, panda) = (
            EmbodimentSpec::builtin("ur5e").unwrap(),
            EmbodimentSpec::builtin("iiwa").unwrap(),
            EmbodimentSpec::builtin("panda").unwrap(),
        );
        // Seven keypoints: the arm's flange, then the gripper's six.
        let names =
            |e: &EmbodimentSpec| e.keypoints.iter().map(|k| (k.name.clone(), k.part.clone())).collect::<Vec<_>>();
        assert_eq!(names(&ur5e).len(), 7);
        assert_eq!(
            names(&ur5e)[..2],
            [("flange".to_string(), "arm".to_string()), ("palm".to_string(), "gripper".to_string())]
        );
        // The IIWA names the UR5e's gripper and so has the same gripper and keypoints.
        assert_eq!(names(&iiwa), names(&ur5e));
        assert_eq!((iiwa.gripper.xml.clone(), iiwa.gripper.joints.len()), (ur5e.gripper.xml.clone(), 6));
        assert_eq!(panda.gripper.direction, [-1.0, 1.0]);
        for e in [&ur5e, &iiwa, &panda] {
            assert!(
                e.family("mounted").unwrap().base_xpos("kitchen", 1.0).is_some() && e.family("on_the_ground").is_ok()
            );
        }
    }

    #[test]
    fn a_missing_gripper_file_is_named() {
        let dir = std::env::temp_dir().join(format!("embodiment-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("claw.toml");
        let iiwa = std::fs::read_to_string(PathBuf::from(ASSETS).join("embodiments/iiwa.toml")).unwrap();
        std::fs::write(&file, iiwa.replace("gripper = \"robotiq_2f85\"", "gripper = \"claw\"")).unwrap();
        let err = EmbodimentSpec::load(&file).unwrap_err().to_string();
        assert!(err.contains("no grippers file 'claw.toml'"), "{err}");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
