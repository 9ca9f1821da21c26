//! The recorded references `verify` checks against: `assets/parity/` embedded in the binary, or
//! a folder of the same layout (`verify --references DIR`), each refused when it is hollow.

use std::collections::BTreeMap;
use std::path::Path;

use libero_interface::RgbImage;
use serde::Deserialize;

use super::VerifyError;

/// The embedded copy of `assets/parity/` (relative path, contents), from `build.rs`.
mod embedded {
    include!(concat!(env!("OUT_DIR"), "/parity_files.rs"));
}

#[derive(Deserialize, PartialEq, Debug)]
pub(super) struct ModelSize {
    pub(super) nq: i32,
    pub(super) nv: i32,
    pub(super) nbody: i32,
    pub(super) ngeom: i32,
}

#[derive(Deserialize)]
pub(super) struct Pose {
    pub(super) pos: [f64; 3],
    pub(super) quat: [f64; 4],
}

#[derive(Deserialize)]
pub(super) struct Snapshot {
    pub(super) eef_pos: [f64; 3],
    pub(super) objects: BTreeMap<String, [f64; 3]>,
    pub(super) success: bool,
}

#[derive(Deserialize)]
pub(super) struct Trajectory {
    pub(super) fixtures: BTreeMap<String, Pose>,
    pub(super) reset_qpos: Vec<f64>,
    pub(super) steps: Vec<Snapshot>,
}

#[derive(Deserialize)]
pub(super) struct Record {
    pub(super) task: String,
    /// Python LIBERO's physics: the model's size, settling and the controller replay. All four
    /// or none: a record of images only (LIBERO-Plus's, whose physics is LIBERO's) has none.
    #[serde(default)]
    pub(super) model: Option<ModelSize>,
    #[serde(default)]
    pub(super) settle: Option<Trajectory>,
    #[serde(default)]
    pub(super) replay_actions: Option<Vec<[f64; 7]>>,
    #[serde(default)]
    pub(super) replay: Option<Trajectory>,
    /// The image PSNR this reference is held to, where stricter than [`super::tolerance::PSNR_DB`]
    /// (LIBERO-Plus's references, recorded on MuJoCo 3.2.3, are held to 45 dB).
    #[serde(default)]
    pub(super) psnr_db: Option<f64>,
}

/// A record's physics, where it has them.
pub(super) struct Physics<'a> {
    pub(super) model: &'a ModelSize,
    pub(super) settle: &'a Trajectory,
    pub(super) replay_actions: &'a [[f64; 7]],
    pub(super) replay: &'a Trajectory,
}

impl Record {
    pub(super) fn physics(&self) -> Option<Physics<'_>> {
        Some(Physics {
            model: self.model.as_ref()?,
            settle: self.settle.as_ref()?,
            replay_actions: self.replay_actions.as_deref()?,
            replay: self.replay.as_ref()?,
        })
    }
}

#[derive(Deserialize)]
pub(super) struct SetFile {
    pub(super) fixtures: BTreeMap<String, Pose>,
}

/// Python LIBERO's renders of a task's init state 0.
pub(super) struct Images {
    pub(super) fixtures: BTreeMap<String, Pose>,
    pub(super) agentview: RgbImage,
    pub(super) wrist: RgbImage,
}

/// One recorded task.
pub struct Reference {
    pub(super) record: Record,
    pub(super) images: Option<Images>,
}

impl Reference {
    pub fn task(&self) -> &str {
        &self.record.task
    }
}

/// The references in a directory laid out as `assets/parity/` (`TASK.json`, and
/// `TASK/{agentview,wrist}.png` with `TASK/set.json`), or the embedded copy (`None`).
pub fn references(dir: Option<&Path>) -> Result<Vec<Reference>, VerifyError> {
    let files: BTreeMap<String, Vec<u8>> = match dir {
        None => embedded::FILES.iter().map(|(p, b)| (p.to_string(), b.to_vec())).collect(),
        Some(d) => read_tree(d, d).map_err(|e| VerifyError::Reference(d.display().to_string(), e.to_string()))?,
    };
    let mut out = Vec::new();
    for (path, bytes) in files.iter().filter(|(p, _)| p.ends_with(".json") && !p.contains('/')) {
        let record: Record =
            serde_json::from_slice(bytes).map_err(|e| VerifyError::Reference(path.clone(), e.to_string()))?;
        let stem = path.trim_end_matches(".json");
        let images = match (
            files.get(&format!("{stem}/set.json")),
            files.get(&format!("{stem}/agentview.png")),
            files.get(&format!("{stem}/wrist.png")),
        ) {
            (None, None, None) => None,
            (Some(set), Some(a), Some(w)) => {
                let set: SetFile = serde_json::from_slice(set)
                    .map_err(|e| VerifyError::Reference(format!("{stem}/set.json"), e.to_string()))?;
                let png =
                    |name: &str, b: &[u8]| read_png(b).map_err(|e| VerifyError::Reference(format!("{stem}/{name}"), e));
                Some(Images {
                    fixtures: set.fixtures,
                    agentview: png("agentview.png", a)?,
                    wrist: png("wrist.png", w)?,
                })
            }
            (set, a, w) => {
                let missing = [("set.json", set.is_none()), ("agentview.png", a.is_none()), ("wrist.png", w.is_none())];
                let missing: Vec<_> = missing.iter().filter(|m| m.1).map(|m| format!("{stem}/{}", m.0)).collect();
                return Err(VerifyError::Reference(
                    path.clone(),
                    format!(
                        "its images are incomplete: {} missing (a reference has all three or none)",
                        missing.join(", ")
                    ),
                ));
            }
        };
        let hollow = |detail: String| VerifyError::Reference(path.clone(), detail);
        hollow_check(&record, images.as_ref()).map_err(hollow)?;
        out.push(Reference { record, images });
    }
    if out.is_empty() {
        return Err(VerifyError::Reference(
            dir.map_or("the embedded references".into(), |d| d.display().to_string()),
            "no TASK.json reference in it".into(),
        ));
    }
    Ok(out)
}

/// A reference must have something to compare in every check it claims: steps, the positions
/// of objects, as many actions as the replay has steps after the first, images of one size.
fn hollow_check(r: &Record, images: Option<&Images>) -> Result<(), String> {
    let parts = [r.model.is_some(), r.settle.is_some(), r.replay_actions.is_some(), r.replay.is_some()];
    let Some(r) = r.physics() else {
        return match (parts.iter().any(|p| *p), images) {
            (true, _) => {
                Err("it records part of `model`, `settle`, `replay_actions` and `replay`: all four or none".into())
            }
            (false, Some(_)) => image_sizes(images),
            (false, None) => Err("it records neither physics nor images: nothing to compare".into()),
        };
    };
    for (name, t) in [("settle", &r.settle), ("replay", &r.replay)] {
        if t.steps.is_empty() {
            return Err(format!("`{name}.steps` is empty: nothing to compare"));
        }
        if t.steps.iter().all(|s| s.objects.is_empty()) {
            return Err(format!("`{name}.steps` record no object positions: nothing to compare them with"));
        }
    }
    if r.replay_actions.len() + 1 != r.replay.steps.len() {
        return Err(format!(
            "`replay_actions` holds {} actions for {} replay steps (it needs one fewer than the steps)",
            r.replay_actions.len(),
            r.replay.steps.len()
        ));
    }
    image_sizes(images)
}

fn image_sizes(images: Option<&Images>) -> Result<(), String> {
    if let Some(i) = images {
        let (a, w) = (&i.agentview, &i.wrist);
        if (a.width, a.height) != (w.width, w.height) || a.width != a.height || a.width == 0 {
            return Err(format!(
                "agentview.png is {}×{} and wrist.png {}×{}: both must be the same square size",
                a.width, a.height, w.width, w.height
            ));
        }
    }
    Ok(())
}

fn read_tree(root: &Path, dir: &Path) -> std::io::Result<BTreeMap<String, Vec<u8>>> {
    let mut out = BTreeMap::new();
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            out.extend(read_tree(root, &path)?);
        } else {
            let rel = path.strip_prefix(root).expect("under the root").to_string_lossy().into_owned();
            out.insert(rel, std::fs::read(&path)?);
        }
    }
    Ok(out)
}

fn read_png(bytes: &[u8]) -> Result<RgbImage, String> {
    let mut reader = png::Decoder::new(bytes).read_info().map_err(|e| e.to_string())?;
    let mut data = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut data).map_err(|e| e.to_string())?;
    if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
        return Err(format!("expected 8-bit RGB, found {:?} {:?}", info.color_type, info.bit_depth));
    }
    data.truncate(info.buffer_size());
    Ok(RgbImage { width: info.width as usize, height: info.height as usize, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_references_are_complete() {
        let refs = references(None).unwrap();
        assert!(refs.len() >= 16, "{} references", refs.len());
        assert!(refs.iter().all(|r| r.images.is_some()), "every reference has Python LIBERO's images");
    }

    /// One embedded reference written to a folder, `edit`ed, and read back.
    fn edited(name: &str, edit: impl Fn(&mut serde_json::Value, &Path)) -> Result<Vec<Reference>, VerifyError> {
        let dir = std::env::temp_dir().join(format!("verify-hollow-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (json, _) = embedded::FILES.iter().find(|(p, _)| p.ends_with(".json") && !p.contains('/')).unwrap();
        let stem = json.trim_end_matches(".json");
        for (path, bytes) in embedded::FILES.iter().filter(|(p, _)| p == json || p.starts_with(&format!("{stem}/"))) {
            let file = dir.join(path);
            std::fs::create_dir_all(file.parent().unwrap()).unwrap();
            std::fs::write(file, bytes).unwrap();
        }
        let mut record: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join(json)).unwrap()).unwrap();
        edit(&mut record, &dir.join(stem));
        std::fs::write(dir.join(json), record.to_string()).unwrap();
        let out = references(Some(&dir));
        std::fs::remove_dir_all(&dir).unwrap();
        out
    }

    #[test]
    fn hollow_references_are_refused_naming_what_is_missing() {
        assert!(edited("as-is", |_, _| {}).is_ok());
        type Edit<'a> = &'a dyn Fn(&mut serde_json::Value, &Path);
        let cases: [(&str, Edit, &str); 5] = [
            ("steps", &|r, _| r["replay"]["steps"] = serde_json::json!([]), "`replay.steps` is empty"),
            ("actions", &|r, _| r["replay_actions"] = serde_json::json!([]), "`replay_actions` holds 0 actions"),
            (
                "objects",
                &|r, _| {
                    for s in r["settle"]["steps"].as_array_mut().unwrap() {
                        s["objects"] = serde_json::json!({});
                    }
                },
                "`settle.steps` record no object positions",
            ),
            ("png", &|_, d| std::fs::remove_file(d.join("agentview.png")).unwrap(), "agentview.png missing"),
            (
                "size",
                &|_, d| {
                    let small = RgbImage { width: 16, height: 16, data: vec![0; 16 * 16 * 3] };
                    crate::observe::camera::write_png(&small, &d.join("wrist.png")).unwrap();
                },
                "both must be the same square size",
            ),
        ];
        for (name, edit, expected) in cases {
            let err = edited(name, edit).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(err.contains(expected), "{name}: {err}");
        }
    }
}
