//! One episode recorded as a dataset stores it. At every observation a policy gets (the last
//! wait step's, then each step's observation substep) the recorder draws both cameras, reads the
//! state and the ground-truth tracks; the action that follows makes it a frame. Images are
//! encoded as they come, so an episode holds compressed video and a few numbers per frame.
//!
//! Orientation: images are stored as openpi's LIBERO converter stores them and LIBERO-trained
//! policies see them, MuJoCo's render turned by 180° (`img[::-1, ::-1]`), that is upright and
//! mirrored left to right. Track pixels are in those images' frame (u from the mirrored left).

use libero_core::observe::camera::Renderer;
use libero_core::observe::tracks::{HORIZON, Tracker};
use libero_core::run::episode::Watcher;
use libero_core::sim::Env;
use libero_interface::{RgbImage, TrackPoint, mirrored_u};

use crate::stats::ImageSampler;
use crate::video::{Encoded, EpisodeEncoder};

/// Gripper keypoints per view, and the wrist view's scene grid (5 × 5).
pub const KEYPOINTS: usize = 7;
pub const GRID: usize = 25;

/// The numbers of one frame.
#[derive(Debug, Clone, Default)]
struct Pending {
    state: [f32; 8],
    joints: Vec<f32>,
    tracks: [Vec<f32>; 3],
    images: Vec<RgbImage>,
}

/// An episode's frames.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub frames: usize,
    /// 8 per frame: eef position, eef axis-angle, the two gripper joints (openpi's state).
    pub state: Vec<f32>,
    /// `joints` per frame: the arm's joint positions, NaN-padded to the dataset's width.
    pub joint_state: Vec<f32>,
    pub action: Vec<f32>,
    /// Per frame, `[u, v, visible]` per point: agentview's 7 keypoints, the wrist's 7, the
    /// wrist's 25 grid points; u and v NaN where a point has no pixel.
    pub tracks: [Vec<f32>; 3],
    /// agentview, wrist.
    pub videos: Vec<Encoded>,
    pub images: Vec<ImageSampler>,
    /// The frames asked for with [`Recorder::keeping`], as drawn (before encoding).
    pub kept: std::collections::BTreeMap<usize, Vec<RgbImage>>,
}

/// The watcher that records an episode, on a renderer the worker lends for it (and keeps).
pub struct Recorder<'r> {
    renderer: &'r mut Renderer,
    tracker: Tracker,
    joints: usize,
    encoders: Vec<EpisodeEncoder>,
    /// Leave out no-op steps (OpenVLA's regenerated LIBERO data: no motion, gripper unchanged).
    drop_noops: bool,
    keep: std::collections::BTreeSet<usize>,
    last_gripper: Option<f64>,
    /// The observation the next action applies to, and the one taken during that action's step
    /// (a step's observation substep comes before the step is reported).
    current: Option<Pending>,
    next: Option<Pending>,
    out: Recording,
    pub error: Option<String>,
}

fn points(points: &[TrackPoint], size: usize, n: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(n * 3);
    for k in 0..n {
        match points.get(k) {
            Some([u, v, vis]) if u.is_finite() && v.is_finite() => {
                out.extend([mirrored_u(*u, size) as f32, *v as f32, *vis as f32]);
            }
            _ => out.extend([f32::NAN, f32::NAN, 0.0]),
        }
    }
    out
}

impl<'r> Recorder<'r> {
    /// Records at the renderer's size.
    pub fn new(
        env: &Env,
        renderer: &'r mut Renderer,
        fps: f32,
        joints: usize,
        drop_noops: bool,
    ) -> Result<Self, String> {
        let size = renderer.size();
        // Recorded images are clean; LIBERO-Plus's sensor noise is for the policy's.
        renderer.set_agentview_noise(None);
        let mut tracker = Tracker::new(env, size).map_err(|e| e.to_string())?;
        tracker.anchor_grid(env).map_err(|e| e.to_string())?;
        let encoders = (0..2)
            .map(|_| EpisodeEncoder::new(size, size, fps))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())?;
        Ok(Recorder {
            renderer,
            tracker,
            joints,
            encoders,
            drop_noops,
            keep: Default::default(),
            last_gripper: None,
            current: None,
            next: None,
            out: Recording { images: vec![ImageSampler::default(), ImageSampler::default()], ..Recording::default() },
            error: None,
        })
    }

    /// Also keeps the images of `frames` as drawn (`wm-eval`'s oracle compares them with the
    /// encoded ones).
    pub fn keeping(mut self, frames: std::collections::BTreeSet<usize>) -> Self {
        self.keep = frames;
        self
    }

    fn try_observe(&mut self, env: &mut Env) -> Result<Pending, String> {
        let mut images = Vec::new();
        for cam in ["agentview", "wrist"] {
            images.push(self.renderer.render(env, cam).map_err(|e| e.to_string())?.mirrored());
        }
        let p = env.proprio();
        let state = p.openpi_state().map(|v| v as f32);
        let mut joints: Vec<f32> = p.joint_pos.iter().map(|&q| q as f32).collect();
        joints.resize(self.joints, f32::NAN);
        let t = self.tracker.observe(env).map_err(|e| e.to_string())?;
        let grid = t.wrist.grid.clone().unwrap_or_default();
        let size = self.renderer.size();
        let tracks = [
            points(&t.agentview.gripper, size, KEYPOINTS),
            points(&t.wrist.gripper, size, KEYPOINTS),
            points(&grid, size, GRID),
        ];
        Ok(Pending { state, joints, tracks, images })
    }

    /// The recorded frames (the last observation, which no action follows, is not one).
    pub fn finish(self) -> Result<Recording, String> {
        if let Some(e) = self.error {
            return Err(e);
        }
        let mut out = self.out;
        out.videos = self.encoders.into_iter().map(EpisodeEncoder::finish).collect();
        Ok(out)
    }
}

impl Watcher for Recorder<'_> {
    fn observation(&mut self, env: &mut Env) {
        if self.error.is_some() {
            return;
        }
        // The wrist grid starts afresh every horizon, as `rollout --tracks` and policies' chunks do.
        let index = self.out.frames + self.current.is_some() as usize;
        if index > 0
            && index.is_multiple_of(HORIZON as usize)
            && let Err(e) = self.tracker.anchor_grid(env)
        {
            self.error = Some(e.to_string());
            return;
        }
        match self.try_observe(env) {
            Ok(p) if self.current.is_none() => self.current = Some(p),
            Ok(p) => self.next = Some(p),
            Err(e) => self.error = Some(e),
        }
    }

    fn step(&mut self, _env: &mut Env, _step: u32, action: &[f64; 7]) {
        if self.error.is_some() {
            return;
        }
        let Some(p) = self.current.take() else {
            self.error = Some("a step without an observation before it".into());
            return;
        };
        self.current = self.next.take();
        // OpenVLA's `regenerate_libero_dataset.py`: a step is a no-op when the arm's command is
        // (almost) zero and the gripper command repeats the previous one.
        let still = action[..6].iter().map(|v| v * v).sum::<f64>().sqrt() < 1e-4;
        let noop = still && self.last_gripper == Some(action[6]);
        self.last_gripper = Some(action[6]);
        if self.drop_noops && noop {
            return;
        }
        for (k, img) in p.images.iter().enumerate() {
            if let Err(e) = self.encoders[k].push(img) {
                self.error = Some(e.to_string());
                return;
            }
            self.out.images[k].add(self.out.frames, img);
        }
        let o = &mut self.out;
        if self.keep.contains(&o.frames) {
            o.kept.insert(o.frames, p.images.clone());
        }
        o.state.extend(p.state);
        o.joint_state.extend(p.joints);
        o.action.extend(action.map(|v| v as f32));
        for (k, t) in p.tracks.into_iter().enumerate() {
            o.tracks[k].extend(t);
        }
        o.frames += 1;
    }
}
