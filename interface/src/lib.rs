//! The types a policy sees and returns, shared by the benchmark and every policy crate, so the
//! core never depends on a concrete policy.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

mod image;
mod registry;
mod selection;

pub use image::{RgbImage, View, mirrored_u};
pub use registry::{Catalog, Constructor, Entry, Registry};
pub use selection::{
    Conditioning, Critic, Decision, FrameScores, PredictionScores, Rollout, SampleRequest, Simulator, TrueFutures,
    WorldModel,
};

/// Which of a task's texts is the policy's prompt (and a dataset's task text): the same choice
/// for `eval` (`openpi:...?prompt=`) and `collect --prompt`, so a dataset and the evaluation of
/// what is trained on it can agree.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Prompt {
    /// The BDDL `:language`, or a variant's rewritten instruction.
    #[default]
    Bddl,
    /// LIBERO's `task.language` from the file name, as openpi's LIBERO example sends.
    Libero,
}

impl Prompt {
    pub fn text(self, task: &TaskInfo) -> &str {
        match self {
            Prompt::Bddl => &task.instruction,
            Prompt::Libero => &task.libero_language,
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Prompt::Bddl => "bddl (the BDDL's language instruction)",
            Prompt::Libero => "libero (LIBERO's task.language from the file name)",
        }
    }
}

/// What the benchmark tells a policy when an episode starts.
#[derive(Debug, Clone, Default)]
pub struct TaskInfo {
    pub id: String,
    /// The BDDL `(:language ...)` text.
    pub instruction: String,
    /// LIBERO's `task.language`, derived from the BDDL file name ("pick up the black bowl ..."):
    /// what openpi's LIBERO client sends and LIBERO-trained checkpoints saw. For variants that
    /// rewrite the instruction (LIBERO-PRO's Task category) only `instruction` is right.
    pub libero_language: String,
    pub embodiment: String,
    pub max_steps: u32,
    /// Actions of each chunk executed before the policy is asked again (`--replan`).
    pub replan: usize,
    /// Cameras a policy may ask for in [`Needs`].
    pub cameras: Vec<String>,
}

/// What a policy needs rendered each step. Physics-only policies ask for no cameras, and then
/// nothing is rendered.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Needs {
    /// Camera names: `agentview`, `wrist`.
    pub cameras: Vec<String>,
    pub image_size: usize,
    /// Ground-truth visual tracks in each observation (pixels of an `image_size` image).
    pub tracks: bool,
    /// The simulator's state as a [`World`] in each observation: for scripted experts and
    /// oracles only, never for a policy being evaluated.
    pub privileged: bool,
    /// A [`Simulator`] in [`Policy::act_with`]: for oracle world models only.
    pub simulator: bool,
}

/// What a policy's client does to an observation before its model sees it, as a run's protocol
/// fingerprint records it. Local policies take the observation as it is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Preprocessing {
    /// What is done to the images (`as rendered` for none).
    pub images: String,
    /// Which instruction is sent (`instruction`: the task's, as the episode gives it).
    pub prompt: String,
}

impl Default for Preprocessing {
    fn default() -> Self {
        Preprocessing { images: "as rendered".into(), prompt: "instruction".into() }
    }
}

/// A track point in pixels of an upright image: `[u, v, visible]` (u right, v down, origin at the
/// top-left pixel's corner; visible is 1 or 0).
pub type TrackPoint = [f64; 3];

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ViewTracks {
    /// The embodiment's 7 gripper keypoints.
    pub gripper: Vec<TrackPoint>,
    /// The 5×5 wrist-view scene grid (wrist view only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grid: Option<Vec<TrackPoint>>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Tracks {
    pub agentview: ViewTracks,
    pub wrist: ViewTracks,
}

/// Per view (`agentview`, `wrist`), N points (in [`ViewTracks::points`] order) × T steps ×
/// `[u, v]`: predicted, planned or observed tracks over a chunk.
pub type TrackSeries = BTreeMap<String, Vec<Vec<[f64; 2]>>>;

impl Tracks {
    /// Appends this step's points to `series`.
    pub fn append_to(&self, series: &mut TrackSeries) {
        for (view, v) in [("agentview", &self.agentview), ("wrist", &self.wrist)] {
            let points = series.entry(view.to_string()).or_default();
            points.resize(v.points().count(), Vec::new());
            for (track, p) in points.iter_mut().zip(v.points()) {
                track.push([p[0], p[1]]);
            }
        }
    }
}

impl ViewTracks {
    /// Gripper keypoints, then grid points: the order of predicted tracks.
    pub fn points(&self) -> impl Iterator<Item = &TrackPoint> {
        self.gripper.iter().chain(self.grid.iter().flatten())
    }
}

/// Robot state as LIBERO's observables report it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Proprio {
    pub joint_pos: Vec<f64>,
    pub joint_vel: Vec<f64>,
    pub gripper_qpos: Vec<f64>,
    pub gripper_qvel: Vec<f64>,
    /// `robot0_eef_pos`: the grip site, world frame, metres.
    pub eef_pos: [f64; 3],
    /// `robot0_eef_quat` as `[w, x, y, z]`.
    pub eef_quat: [f64; 4],
}

impl Proprio {
    /// openpi's 8-D LIBERO state: eef position, eef axis-angle, two gripper joints.
    pub fn openpi_state(&self) -> [f64; 8] {
        let aa = quat_to_axis_angle(self.eef_quat);
        let g = |i: usize| self.gripper_qpos.get(i).copied().unwrap_or(0.0);
        [self.eef_pos[0], self.eef_pos[1], self.eef_pos[2], aa[0], aa[1], aa[2], g(0), g(1)]
    }
}

/// robosuite's `quat2axisangle` for a `[w, x, y, z]` quaternion.
pub fn quat_to_axis_angle(q: [f64; 4]) -> [f64; 3] {
    let w = q[0].clamp(-1.0, 1.0);
    let den = (1.0 - w * w).sqrt();
    if den.abs() < 1e-12 {
        return [0.0; 3];
    }
    let angle = 2.0 * w.acos();
    [q[1] * angle / den, q[2] * angle / den, q[3] * angle / den]
}

#[derive(Debug, Clone, Default)]
pub struct Observation {
    /// Control step index within the episode (after the wait steps).
    pub step: u32,
    pub images: BTreeMap<String, RgbImage>,
    pub state: Proprio,
    pub instruction: String,
    /// Present when the policy's [`Needs`] ask for tracks; the wrist grid is re-seeded at the
    /// start of every chunk.
    pub tracks: Option<Tracks>,
    /// Present when the policy's [`Needs`] ask for privileged state.
    pub world: Option<World>,
}

/// A rigid frame: world position and row-major rotation (local to world).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Frame {
    pub pos: [f64; 3],
    pub mat: [f64; 9],
}

impl Frame {
    /// A point given in this frame, in world coordinates.
    pub fn to_world(&self, p: [f64; 3]) -> [f64; 3] {
        let m = &self.mat;
        std::array::from_fn(|r| self.pos[r] + m[3 * r] * p[0] + m[3 * r + 1] * p[1] + m[3 * r + 2] * p[2])
    }

    /// A world point in this frame's coordinates.
    pub fn to_local(&self, p: [f64; 3]) -> [f64; 3] {
        let (m, d) = (&self.mat, [p[0] - self.pos[0], p[1] - self.pos[1], p[2] - self.pos[2]]);
        std::array::from_fn(|c| m[c] * d[0] + m[3 + c] * d[1] + m[6 + c] * d[2])
    }

    /// Column `c` of the rotation: the frame's local axis `c` in world coordinates.
    pub fn axis(&self, c: usize) -> [f64; 3] {
        [self.mat[c], self.mat[3 + c], self.mat[6 + c]]
    }
}

/// The simulator's state as a scripted expert plans from it: the goal, and every object's pose,
/// collision geometry, joints and regions.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct World {
    /// The BDDL goal conjunction, in file order, with whether each atom holds now.
    pub goal: Vec<GoalAtom>,
    /// Movable objects and fixtures by BDDL name.
    pub objects: BTreeMap<String, WorldObject>,
    /// Region sites by name (`plate_1_contain_region`, `main_table_plate_region`).
    pub regions: BTreeMap<String, WorldRegion>,
    /// The robot's grip site (`robot0_eef_pos`) and its gripper keypoints by name (the
    /// embodiment spec's `left_fingertip`, `right_fingertip`, ...), world frame.
    pub grip: Frame,
    pub keypoints: BTreeMap<String, [f64; 3]>,
    /// The gripper's collision geoms (the arm's hand link and all below it), each as a box, for
    /// the clearance of a hand about to go somewhere.
    pub hand: Vec<Part>,
    /// The arm's root body (`robot0_base`), world frame: a hand pointing straight down cannot
    /// reach what stands close in front of it.
    pub base: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalAtom {
    /// Lower case: `on`, `in`, `open`, `close`, `turnon`, `turnoff`, `up`.
    pub predicate: String,
    pub args: Vec<String>,
    pub holds: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldObject {
    /// LIBERO's object category (`akita_black_bowl`, `microwave`).
    pub category: String,
    /// Has a free joint (can be picked up).
    pub movable: bool,
    /// The root body `{name}_main`, whose origin LIBERO's predicates test.
    pub frame: Frame,
    /// LIBERO's `bottom_site` and `top_site` offsets and `horizontal_radius_site`, in `frame`.
    pub bottom_offset: [f64; 3],
    pub top_offset: [f64; 3],
    pub horizontal_radius: f64,
    /// The collision geoms, each as a box.
    pub parts: Vec<Part>,
    /// Hinge and slide joints (doors, drawers, knobs).
    pub joints: Vec<WorldJoint>,
}

/// A collision geom as a box: its world frame, and its bounding box in that frame (centre and
/// half sizes; exact for boxes, the mesh's bounds for meshes).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Part {
    /// The body the geom belongs to.
    pub body: String,
    pub frame: Frame,
    pub center: [f64; 3],
    pub half: [f64; 3],
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldJoint {
    pub name: String,
    pub slide: bool,
    pub qpos: f64,
    pub range: [f64; 2],
    /// World position of the joint and its axis.
    pub anchor: [f64; 3],
    pub axis: [f64; 3],
    /// The body the joint moves.
    pub body: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldRegion {
    pub frame: Frame,
    /// Half sizes, as LIBERO's region tests use them.
    pub size: [f64; 3],
    /// The object the site belongs to; `None` for a table region.
    pub parent: Option<String>,
    /// Joints of the body holding the site (a drawer's slide), which `Open`/`Close` of the
    /// region test.
    pub joints: Vec<String>,
}

/// H actions of LIBERO's OSC_POSE: `[dx, dy, dz, rx, ry, rz, gripper]`, each in [-1, 1]
/// (gripper -1 opens, +1 closes). An empty chunk ends the episode.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ActionChunk {
    pub actions: Vec<[f64; 7]>,
    /// Predicted tracks for the chunk's steps, step 0 being after the first action.
    pub tracks: Option<TrackSeries>,
    /// Set by a selection policy: the candidates' scores and the one executed.
    pub decision: Option<Decision>,
    /// The server's own inference time for this chunk, in seconds (openpi's `server_timing`).
    pub server_seconds: Option<f64>,
}

/// Why a policy, world model or critic could not answer, by kind, so the benchmark can tell a
/// policy's failure from an infrastructure failure (`error_kind` in `episodes.jsonl`).
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The policy's name or arguments are wrong (a usage error, found before anything runs).
    #[error("{0}")]
    Spec(String),
    /// The server cannot be reached, or the connection was lost.
    #[error("{0}")]
    Connection(String),
    /// The server did not answer in time.
    #[error("{0}")]
    Timeout(String),
    /// The server raised an error; `traceback` is what it sent.
    #[error("{url}: the server failed:\n{traceback}")]
    Server { url: String, traceback: String },
    /// A reply that is not what the protocol says (missing keys, wrong shapes).
    #[error("{0}")]
    BadReply(String),
    /// An action that is not 7 finite numbers.
    #[error("{0}")]
    InvalidAction(String),
    /// The policy could not act (the scripted expert on a goal it cannot plan, say).
    #[error("{0}")]
    Failed(String),
    /// The simulator a policy borrowed failed (rendering or tracks in an oracle's rollout).
    #[error("{0}")]
    Simulator(String),
}

pub trait Policy: Send {
    fn needs(&self) -> Needs;
    /// Opens whatever the policy talks to (a server's websocket and its metadata frame) and
    /// fails if it cannot, so a run can refuse to start rather than fail every episode. Local
    /// policies are always ready.
    fn connect(&mut self) -> Result<(), PolicyError> {
        Ok(())
    }
    fn reset(&mut self, task: &TaskInfo, seed: u64) -> Result<(), PolicyError>;
    fn act(&mut self, obs: &Observation) -> Result<ActionChunk, PolicyError>;

    /// What the policy's client does to observations (for the run's fingerprint).
    fn preprocessing(&self) -> Preprocessing {
        Preprocessing::default()
    }

    /// Called instead of [`Policy::act`] when [`Needs::simulator`] is set.
    fn act_with(&mut self, obs: &Observation, _sim: &mut dyn Simulator) -> Result<ActionChunk, PolicyError> {
        self.act(obs)
    }

    /// `request.k` candidate chunks for a selection loop. The default asks [`Policy::act`] `k`
    /// times, which gives distinct samples only for a stochastic policy.
    fn sample(
        &mut self,
        obs: &Observation,
        request: &SampleRequest,
        _sim: Option<&mut dyn Simulator>,
    ) -> Result<Vec<ActionChunk>, PolicyError> {
        (0..request.k).map(|_| self.act(obs)).collect()
    }

    /// Which of the last [`Policy::sample`]'s candidates is executed, for a proposer that plans
    /// with internal state.
    fn executed(&mut self, _candidate: usize) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_map_points_both_ways() {
        // A quarter turn about z, moved to (1, 2, 3): local x is world y.
        let f = Frame { pos: [1.0, 2.0, 3.0], mat: [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0] };
        assert_eq!(f.to_world([1.0, 0.0, 0.0]), [1.0, 3.0, 3.0]);
        assert_eq!(f.axis(0), [0.0, 1.0, 0.0]);
        assert_eq!(f.to_local(f.to_world([0.5, -0.25, 2.0])), [0.5, -0.25, 2.0]);
    }

    #[test]
    fn axis_angle_of_a_quarter_turn_about_z() {
        let h = std::f64::consts::FRAC_PI_4;
        let aa = quat_to_axis_angle([h.cos(), 0.0, 0.0, h.sin()]);
        assert!((aa[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && aa[0].abs() < 1e-12);
        assert_eq!(quat_to_axis_angle([1.0, 0.0, 0.0, 0.0]), [0.0; 3]);
    }
}
