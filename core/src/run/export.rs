//! Exported episodes: one NumPy `.npz` per episode with the executed actions, the robot state
//! and the ground-truth visual tracks after every control step, readable with `numpy.load`.
//!
//! Arrays (T = policy steps; row t is the state after action t):
//! `actions` (T, 7) f8; `eef_pos` (T, 3), `eef_quat` (T, 4, w x y z), `joint_pos` (T, arm
//! joints), `gripper_qpos` (T, gripper joints), `state` (T, 8: openpi's LIBERO state) f8;
//! `tracks_agentview_gripper` and `tracks_wrist_gripper` (T, 7, 3) and `tracks_wrist_grid`
//! (T, 25, 3) f8, `[u, v, visible]` in pixels of a `size` × `size` upright image (divide u and v
//! by `size` for TAP-Vid/ATM's normalized coordinates; a grid point that hit nothing is NaN);
//! `image_size` () i8; `success` () bool. The wrist grid is re-seeded every
//! [`HORIZON`](crate::observe::tracks::HORIZON) steps, as for a policy's chunks.

use std::io::Write;
use std::path::Path;

use crate::observe::tracks::{HORIZON, TrackError, Tracker};
use crate::sim::env::Env;

/// Track pixels are of LIBERO's 256 × 256 camera images.
pub const IMAGE_SIZE: usize = 256;

/// One array of an `.npz`: NumPy dtype descriptor, shape and little-endian bytes.
struct Array {
    descr: &'static str,
    shape: Vec<usize>,
    data: Vec<u8>,
}

impl Array {
    fn f64s(shape: Vec<usize>, values: impl IntoIterator<Item = f64>) -> Self {
        Array { descr: "<f8", shape, data: values.into_iter().flat_map(f64::to_le_bytes).collect() }
    }

    /// The `.npy` file: magic, version 1.0, the header dict padded to 64 bytes, the data.
    fn npy(&self) -> Vec<u8> {
        let shape = match self.shape.len() {
            0 => "()".to_string(),
            1 => format!("({},)", self.shape[0]),
            _ => format!("({})", self.shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
        };
        let mut header = format!("{{'descr': '{}', 'fortran_order': False, 'shape': {shape}, }}", self.descr);
        let unpadded = 10 + header.len() + 1;
        header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend((header.len() as u16).to_le_bytes());
        out.extend(header.as_bytes());
        out.extend(&self.data);
        out
    }
}

/// Collects an episode step by step and writes it as an `.npz`.
pub struct EpisodeLog {
    tracker: Tracker,
    size: usize,
    actions: Vec<[f64; 7]>,
    eef_pos: Vec<f64>,
    eef_quat: Vec<f64>,
    joint_pos: Vec<f64>,
    gripper_qpos: Vec<f64>,
    state: Vec<f64>,
    agentview: Vec<f64>,
    wrist: Vec<f64>,
    grid: Vec<f64>,
}

impl EpisodeLog {
    /// Tracks in pixels of a `size` × `size` image; the wrist grid is seeded on the current state.
    pub fn new(env: &Env, size: usize) -> Result<Self, TrackError> {
        let mut tracker = Tracker::new(env, size)?;
        tracker.anchor_grid(env)?;
        Ok(EpisodeLog {
            tracker,
            size,
            actions: vec![],
            eef_pos: vec![],
            eef_quat: vec![],
            joint_pos: vec![],
            gripper_qpos: vec![],
            state: vec![],
            agentview: vec![],
            wrist: vec![],
            grid: vec![],
        })
    }

    /// Records policy step `step` (1-based, after `action` was applied).
    pub fn record(&mut self, env: &Env, step: u32, action: &[f64; 7]) -> Result<(), TrackError> {
        let p = env.proprio();
        self.actions.push(*action);
        self.eef_pos.extend(p.eef_pos);
        self.eef_quat.extend(p.eef_quat);
        self.joint_pos.extend(&p.joint_pos);
        self.gripper_qpos.extend(&p.gripper_qpos);
        self.state.extend(p.openpi_state());
        let t = self.tracker.observe(env)?;
        self.agentview.extend(t.agentview.gripper.iter().flatten());
        self.wrist.extend(t.wrist.gripper.iter().flatten());
        self.grid.extend(t.wrist.grid.iter().flatten().flatten());
        if step.is_multiple_of(HORIZON) {
            self.tracker.anchor_grid(env)?;
        }
        Ok(())
    }

    /// Writes the episode to `path` (deflated), creating its folder.
    pub fn write(&self, path: &Path, success: bool) -> std::io::Result<()> {
        let t = self.actions.len();
        let per_step = |v: &Vec<f64>| v.len().checked_div(t).unwrap_or(0);
        let arrays = [
            ("actions", Array::f64s(vec![t, 7], self.actions.iter().flatten().copied())),
            ("eef_pos", Array::f64s(vec![t, 3], self.eef_pos.iter().copied())),
            ("eef_quat", Array::f64s(vec![t, 4], self.eef_quat.iter().copied())),
            ("joint_pos", Array::f64s(vec![t, per_step(&self.joint_pos)], self.joint_pos.iter().copied())),
            ("gripper_qpos", Array::f64s(vec![t, per_step(&self.gripper_qpos)], self.gripper_qpos.iter().copied())),
            ("state", Array::f64s(vec![t, 8], self.state.iter().copied())),
            (
                "tracks_agentview_gripper",
                Array::f64s(vec![t, per_step(&self.agentview) / 3, 3], self.agentview.iter().copied()),
            ),
            ("tracks_wrist_gripper", Array::f64s(vec![t, per_step(&self.wrist) / 3, 3], self.wrist.iter().copied())),
            ("tracks_wrist_grid", Array::f64s(vec![t, per_step(&self.grid) / 3, 3], self.grid.iter().copied())),
            ("image_size", Array { descr: "<i8", shape: vec![], data: (self.size as i64).to_le_bytes().to_vec() }),
            ("success", Array { descr: "|b1", shape: vec![], data: vec![success as u8] }),
        ];
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let tmp = path.with_extension("npz.partial");
        let mut zip = zip::ZipWriter::new(std::fs::File::create(&tmp)?);
        let options = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
        for (name, array) in arrays {
            zip.start_file(format!("{name}.npy"), options).map_err(std::io::Error::other)?;
            zip.write_all(&array.npy())?;
        }
        zip.finish().map_err(std::io::Error::other)?.sync_all()?;
        // Renamed into place only when complete, so an interrupted run leaves no half file.
        std::fs::rename(&tmp, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_headers_are_numpy_format_1_aligned_to_64_bytes() {
        let a = Array::f64s(vec![2, 3], [0.0; 6]).npy();
        assert_eq!(&a[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([a[8], a[9]]) as usize;
        assert_eq!((10 + len) % 64, 0);
        let header = std::str::from_utf8(&a[10..10 + len]).unwrap();
        assert!(
            header.starts_with("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), }") && header.ends_with('\n')
        );
        assert_eq!(a.len(), 10 + len + 48);
        let scalar = Array { descr: "|b1", shape: vec![], data: vec![1] }.npy();
        assert!(std::str::from_utf8(&scalar[10..scalar.len() - 1]).unwrap().contains("'shape': ()"));
    }
}
