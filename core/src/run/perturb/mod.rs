//! Perturbations during an episode, as data (LIBERO-PRO 2.0's static and dynamic cases): a
//! trigger, a window, an effect. The episode loop asks the [`Runtime`] at four places only — at
//! reset, before each policy step (triggers fire, windows end, the scene changes), on each
//! observation, and on the action on its way to the controller — so a new perturbation is a new
//! value, not a new branch of the loop. Each start and end is an [`Event`] of the episode's
//! record.
//!
//! The triggers and effects follow LIBERO-PRO 2.0's `NonPhysicalPerturbationRuntime`
//! (`simulator-source/libero/libero/envs/nonphysical_perturbations.py`, commit 0445f96):
//! `_dynamic_triggered` for the triggers, `apply_static` and `before_simulation_step` for the
//! scene, `transform_observation` and `transform_action` for what the policy sees and sends.
//! Its step counts policy steps from 0 after the settling steps (`begin_perturbation_rollout`),
//! as ours do; an observation taken after step `t` is transformed as of step `t`, so the policy
//! deciding at step `t + 1` sees it (the first observation is transformed as of step 0, before
//! any event can have started).

mod images;
mod place;
mod regress;
mod runtime;

use serde::{Deserialize, Serialize};

pub use crate::task::goal::Role;
pub use runtime::Runtime;

/// What starts a perturbation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Trigger {
    /// When the episode is reset, before the settling steps (a static case's `apply_static`);
    /// observation and action effects act from the first observation.
    Reset,
    /// At this policy step.
    Step(u32),
    /// The end effector within `distance` m of any entity the goal names (`task_phase`: its
    /// runtime's `trigger_distance_m`, 0.15).
    Near { distance: f64 },
    /// The end effector within `distance` m of the goal's object, or of `of` (D01's
    /// `approach_or_pregrasp`: 0.12; a released instance watches its first target).
    Approach {
        distance: f64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        of: Option<Role>,
    },
    /// The gripper closing (the last command's gripper value above 0) with the end effector
    /// within `distance` m of the goal's object, or of `of` (D17's `grasp_attempt`: 0.12).
    GraspAttempt {
        distance: f64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        of: Option<Role>,
    },
    /// The goal's object (with `any`, any entity the goal names) lifted `lift` m or slid `slide`
    /// m from where it was at the first step, the gripper closing, and the end effector within
    /// `distance` m of it (D05's and D18's `transport`: 0.025/0.05/0.18 and 0.04/0.06/0.18; D15's
    /// `state_change`, any: 0.025/0.05/0.18).
    Transport {
        lift: f64,
        slide: f64,
        distance: f64,
        #[serde(default)]
        any: bool,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        of: Option<Role>,
    },
    /// The goal's object lifted 0.025 m or slid 0.05 m with the end effector within `distance`
    /// m of where it goes (D02's and D03's `postgrasp_or_preplace`, `preplace`: 0.16).
    Preplace { distance: f64 },
    /// From step `from`, once a goal of several atoms has some holding and some not (D20's
    /// `partial_success_or_safe_stop`: from `EVENT_START`, 48).
    PartialGoal { from: u32 },
}

/// What a perturbation does while it is active.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Effect {
    /// Every image the policy gets is black (D08's `camera_dropout_then_restore`: its runtime's
    /// `np.zeros_like`); fresh images again at the end.
    Blackout,
    /// Every image's values scaled by `gain`, truncated to bytes as NumPy's `astype(uint8)`
    /// truncates (D09's `light_shadow_or_exposure_change`: its runtime's 0.45).
    Exposure { gain: f32 },
    /// Every image's values scaled by `gain` plus Gaussian noise of `sigma` grey levels (from the
    /// episode's stream), clipped to bytes (S19's
    /// `compression_noise_blur_exposure_contamination_or_depth_holes`: its runtime's 0.82 and 12).
    Degrade { gain: f64, sigma: f64 },
    /// Every image's content moved up and left by `1/divisor` of its size, wrapping round (S16's
    /// `intrinsics_fov_resolution_crop_or_distortion`: its runtime's `np.roll` by a twentieth of
    /// robosuite's bottom-up image, rows forward, columns back).
    Shift { divisor: usize },
    /// `offset` added to the end effector's position and to the first three joint positions the
    /// policy reads (S18's `base_tcp_joint_zero_or_grasp_center_calibration`: its runtime's
    /// `[0.006, -0.004, 0.003]`).
    Calibration { offset: [f64; 3] },
    /// The policy's images stay those of the observation before the window (D10's
    /// `drop_repeat_or_freeze_frames`: its runtime copies the previous observation's images).
    FreezeFrames,
    /// The policy's whole observation, images and proprioception, stays the one before the
    /// window (D11's `timestamp_offset_or_state_freeze`).
    FreezeState,
    /// The policy gets the observation of `observation` steps before, and the controller the
    /// policy's command of `action` steps before (S20's `fixed_rate_delay_or_action_window`: 1
    /// and 1; D12's `transient_latency_spike`: 2 and 0). Its runtime keeps the last 4.
    Delay { observation: usize, action: usize },
    /// The arm's six commands stay the last ones applied before the window; the gripper's pass
    /// (D13's `delay_jitter_or_desynchronization`: its runtime's `current[:-1] = previous[:-1]`).
    HoldArm,
    /// At the window's first step the command applied before is applied again instead of the
    /// policy's (D14's `command_drop_or_repeat`).
    RepeatCommand,
    /// The last `chunk` commands before the window are applied again, in order, instead of the
    /// policy's (D15's `stale_chunk_late_chunk_or_replan_interrupt`: `chunk_size` 4 for as many
    /// steps).
    StaleChunk { chunk: usize },
    /// The controller gets `action` instead of the policy's for the window (D16's
    /// `bounded_action_takeover_or_reachable_state_offset`: its runtime's action, 0.12 on x and 0
    /// elsewhere, for 6 steps).
    Takeover { action: [f64; 7] },
    /// The gripper's command is `command` for the window (D17's `grasp_failure_result`: -1, open,
    /// for 40 steps).
    Gripper { command: f64 },
    /// The instruction becomes `instruction` for the rest of the episode, `{instruction}` in it
    /// standing for the episode's own (D21's `equivalent_restatement_or_clarification`; no
    /// restore).
    Restate { instruction: String },
    /// `object` moved by `offset` in the plane, or to the first collision-clear place near it
    /// (`_safe_offset_pose`), then turned by `yaw` about the vertical; with `drop`, put back at
    /// the height it had at the first step (S01/S02: (0.075, 0.045), 0.32/-0.24 rad; D01:
    /// (0.075, 0.035), 0.28; D02: (-0.06, 0.045), -0.24; D06: (0.07, -0.055); D18: (-0.055,
    /// 0.035), dropped). Not undone: the scene goes on from there.
    Move {
        object: Role,
        offset: [f64; 2],
        #[serde(default)]
        yaw: f64,
        #[serde(default)]
        drop: bool,
    },
    /// Two entities exchange their places in the plane (S04's `planar_object_position_swap`).
    Swap { a: Role, b: Role },
    /// Every geom of `objects` coloured `rgb` (S13's `color_texture_reflection_or_surface_state`:
    /// (0.18, 0.72, 0.38)).
    Recolor { objects: Role, rgb: [f32; 3] },
    /// Every visible geom's colour shifted to a cool, less saturated one and the lights dimmed by
    /// `lights` (S14's `foreground_background_contrast_or_scene_domain`: 0.64).
    Palette { lights: f64 },
    /// Every light's diffuse and ambient colour scaled by `factor` (D09's light change: 0.48).
    /// Not undone within the episode.
    Lights { factor: f64 },
    /// `camera` moved by `offset` m and its field of view scaled by `fovy` (S15: agentview
    /// +(0.045, -0.035, 0.025); S16: fovy × 1.12; D07: +(0.025, -0.018, 0.012), kept).
    Camera {
        camera: String,
        #[serde(default)]
        offset: [f64; 3],
        #[serde(default = "one")]
        fovy: f64,
    },
    /// A prop (a body the task's `props` variation added out of sight) put in place; at the
    /// window's end, if it has one, out of sight again (S03, S05, S10, S12 at reset; D03, D04,
    /// D05 when triggered, D04 removed after 24 steps). A static one that lands within 0.055 m
    /// of another entity moves 0.11 m along y, as `apply_static` moves it.
    Place { prop: String, at: Placement },
    /// The first goal atom done is undone: its object moved to a clear place where it no longer
    /// holds (0.10 to 0.22 m in eight directions), or its articulated part set to the middle of
    /// the opposite state's default range (D20's `interrupt_regress_then_continue`).
    Regress,
    /// `offset` added to the arm's joint positions at reset, the controller's posture target
    /// left at home (S17's `initial_joints_eef_orientation_or_gripper_opening`: (0.035, -0.025,
    /// 0.02, 0, 0, 0, 0)).
    ArmOffset { offset: Vec<f64> },
}

/// Where a prop goes (`apply_static`, `before_simulation_step`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Placement {
    /// Under `of`, which is raised by `raise` m; the prop's origin 0.01 m below where `of` was
    /// (S03: a support riser under the receiver, raised 0.05).
    Under { of: Role, raise: f64 },
    /// On the path from the goal's object to its destination, `fraction` of the way and `aside`
    /// m to the left of it, turned across it (S05: a barrier at 0.58, 0.035; D05: 0.62, 0.025).
    Across { fraction: f64, aside: f64 },
    /// `offset` m from `of` (S10: a foam brick at the receiver + (0.16, -0.12, 0.03); D03: at
    /// the destination + (0, 0, 0.025)).
    Beside { of: Role, offset: [f64; 3] },
    /// Between the agentview camera and `of`, `fraction` of the way, 0.08 m lower, facing the
    /// camera (`_camera_occluder_pose`; S12 and D04: 0.62).
    InView { of: Role, fraction: f64 },
}

fn one() -> f64 {
    1.0
}

/// One perturbation of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Perturbation {
    /// The case it stands for (`D10`, ...), as events name it.
    pub case: String,
    pub trigger: Trigger,
    /// Policy steps it acts for once triggered (0: until the episode ends).
    pub window: u32,
    pub effect: Effect,
}

impl Perturbation {
    pub fn validate(&self) -> Result<(), String> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let distances: &[f64] = match &self.trigger {
            Trigger::Near { distance }
            | Trigger::Approach { distance, .. }
            | Trigger::GraspAttempt { distance, .. }
            | Trigger::Preplace { distance } => &[*distance],
            Trigger::Transport { lift, slide, distance, .. } => &[*lift, *slide, *distance],
            Trigger::Reset | Trigger::Step(_) | Trigger::PartialGoal { .. } => &[],
        };
        if !distances.iter().all(|d| d.is_finite() && *d >= 0.0) {
            return Err(format!("trigger {:?}: its distances must be finite numbers, 0 or more", self.trigger));
        }
        match &self.effect {
            Effect::Exposure { gain } if !(gain.is_finite() && *gain >= 0.0) => {
                Err(format!("exposure: gain {gain} must be a finite number, 0 or more"))
            }
            Effect::Degrade { gain, sigma }
                if !(gain.is_finite() && *gain >= 0.0 && sigma.is_finite() && *sigma >= 0.0) =>
            {
                Err(format!("degrade: gain {gain} and sigma {sigma} must be finite numbers, 0 or more"))
            }
            Effect::Shift { divisor: 0 } => Err("shift: the divisor must be at least 1".into()),
            Effect::Takeover { action } if !action.iter().all(|v| v.is_finite() && v.abs() <= 1.0) => {
                Err(format!("takeover: action {action:?} must be finite, within -1..=1"))
            }
            Effect::Gripper { command } if !(command.is_finite() && command.abs() <= 1.0) => {
                Err(format!("gripper: command {command} must be within -1..=1"))
            }
            Effect::Calibration { offset } if !finite(offset) => {
                Err(format!("calibration: offset {offset:?} must be finite"))
            }
            Effect::Restate { instruction } if instruction.trim().is_empty() => {
                Err("restate: an empty instruction".into())
            }
            Effect::Delay { observation, action } if *observation > 3 || *action > 3 => {
                Err(format!("delay: {observation} and {action} steps; at most 3 (the runtime keeps the last 4)"))
            }
            Effect::StaleChunk { chunk } if !(1..=4).contains(chunk) => {
                Err(format!("stale_chunk: {chunk} commands; 1 to 4 (the runtime keeps the last 4)"))
            }
            Effect::Move { offset, yaw, .. } if !(finite(offset) && yaw.is_finite()) => {
                Err(format!("move: offset {offset:?} and yaw {yaw} must be finite"))
            }
            Effect::Camera { offset, fovy, .. } if !(finite(offset) && fovy.is_finite() && *fovy > 0.0) => {
                Err(format!("camera: offset {offset:?} must be finite and fovy {fovy} above 0"))
            }
            Effect::Lights { factor } | Effect::Palette { lights: factor }
                if !(factor.is_finite() && *factor >= 0.0) =>
            {
                Err(format!("lights: factor {factor} must be a finite number, 0 or more"))
            }
            Effect::ArmOffset { offset } if !finite(offset) => Err(format!("arm_offset: {offset:?} must be finite")),
            _ => Ok(()),
        }
    }
}

/// A perturbation starting or ending, at a policy step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub step: u32,
    pub case: String,
    /// `start` or `end`.
    pub event: String,
    /// What it did (a restatement's text, what moved where).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
}
