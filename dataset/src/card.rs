//! The dataset card, `README.md`: where the episodes come from and how to read them.

use crate::layout::{Format, Keys, Layout};

/// What the dataset card (`README.md`) says besides the counts.
#[derive(Debug, Clone, Default)]
pub struct Card {
    pub suite: String,
    pub policy: String,
    pub seeds: Vec<u64>,
    pub episodes_per_task: usize,
    pub success_only: bool,
    pub drop_noops: bool,
    pub prompt: libero_interface::Prompt,
    /// The protocol fingerprint, as `report.md` prints it.
    pub fingerprint: String,
    pub command: String,
}

impl Card {
    pub(crate) fn markdown(&self, l: &Layout, episodes: usize, frames: usize, tasks: usize) -> String {
        let names = l.keys.names();
        format!(
            "---\nlicense: mit\ntask_categories:\n- robotics\ntags:\n- LeRobot\n- libero\n- libero-integral\nconfigs:\n- config_name: default\n  data_files: data/*/*.parquet\n---\n\n\
# libero-integral: {suite}\n\n\
{episodes} episodes, {frames} frames, {tasks} tasks, collected by libero-integral with `{command}`.\n\n\
- Source suite: `{suite}`; policy: `{policy}`; seeds: {seeds}; {per} episodes per task and seed.\n\
- Kept: {kept}{noops}.\n\
- Task texts: {prompt}; evaluate with the same choice (`eval` sends the BDDL's by default, LIBERO's with `openpi:...?prompt=libero`).\n\
- Format: LeRobot {version}, keys `{keys}`; images {size}×{size}, H.264 (yuv420p) in MP4; frames at the 20 Hz control rate (labelled {fps} fps; a label, never a subsampling).\n\
- Images (`{img}`, `{wrist}`): upright and mirrored left to right, as openpi's LIBERO converter stores them.\n\
- State `{state}`: end-effector position, axis-angle, two gripper joints (openpi's 8-D); `{joints}`: the arm's joints, NaN-padded to {jw}; actions `{action}`: LIBERO's 7-D delta end-effector commands.\n\
- Tracks, exact from kinematics: `{t0}` and `{t1}` are the gripper's 7 keypoints in the agent and wrist views, `{t2}` the wrist view's 5×5 scene grid (anchored anew every 16 steps); each point is `[u, v, visible]` in pixels of the stored images, u and v NaN where a point has no pixel (left out of `meta/stats.json`).\n\
- Each episode's identity is in {identity}: `libero/task`, `libero/seed`, `libero/episode`, `libero/init_index`, `libero/variant`, `libero/success`: `libero-integral rollout` re-simulates it.\n\n\
## Protocol fingerprint\n\n{fingerprint}",
            suite = self.suite,
            command = self.command,
            policy = self.policy,
            seeds = self.seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
            per = self.episodes_per_task,
            kept = if self.success_only {
                "successful episodes only"
            } else {
                "every episode, successful or not (`libero/success`)"
            },
            noops = if self.drop_noops {
                "; no-op actions dropped as OpenVLA's regenerated LIBERO data drops them"
            } else {
                ""
            },
            version = match l.format {
                Format::V30 => "v3.0",
                Format::V21 => "v2.1",
            },
            identity = l.format.episodes_meta(),
            keys = match l.keys {
                Keys::Openpi => "openpi",
                Keys::Lerobot => "lerobot",
            },
            size = l.size,
            fps = l.fps,
            img = names.images[0],
            wrist = names.images[1],
            state = names.state,
            joints = names.joints,
            jw = l.joints,
            action = names.action,
            t0 = names.tracks[0],
            t1 = names.tracks[1],
            t2 = names.tracks[2],
            fingerprint = self.fingerprint,
            prompt = self.prompt.describe(),
        )
    }
}
