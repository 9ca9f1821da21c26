//! One simulated episode: MuJoCo state, the OSC_POSE controller and the gripper, stepped the way
//! robosuite steps LIBERO (20 Hz control, 25 substeps of 2 ms).

use std::sync::Arc;

use mujoco_rs::mujoco_c::{mj_forward, mj_fullM, mj_jacSite, mj_step1, mj_step2, mjModel, mjtWarning};
use mujoco_rs::prelude::*;
use nalgebra::{DMatrix, Matrix3, Vector3};

use libero_interface::Proprio;

use crate::scene::Scene;
use crate::sim::compiled::CompiledScene;
use crate::sim::control::{ArmState, Gripper, OscPose};
use crate::sim::edit::{self, Pristine};

mod reset;

pub const SUBSTEPS: usize = 25;
/// robosuite samples observations on substep 24 of 25 (its observable timer).
pub const OBSERVATION_SUBSTEP: usize = SUBSTEPS - 2;
pub const DUMMY_ACTION: [f64; 7] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0];

#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error(transparent)]
    InitState(#[from] crate::sim::init_states::InitStateError),
    #[error(transparent)]
    Placement(#[from] crate::sim::placement::PlacementError),
    #[error(
        "{file}: init states have {found} values per row, but this scene needs {expected} (time + {nq} qpos + {nv} qvel); the file does not belong to this task"
    )]
    InitLayout { file: String, found: usize, expected: usize, nq: usize, nv: usize },
    #[error("action has {0} values; LIBERO's OSC_POSE actions have 7 (dx dy dz rx ry rz gripper)")]
    ActionDim(usize),
    #[error("action {0:?} contains NaN or infinity")]
    ActionNotFinite(Vec<f64>),
    #[error(
        "the simulation became unstable (MuJoCo found bad {0} and reset its state); the policy's actions blew it up"
    )]
    Unstable(&'static str),
    #[error("unknown object '{0}' (this scene has: {1})")]
    UnknownObject(String, String),
    #[error("'{0}' has no free joint, so its pose cannot be set")]
    NotMovable(String),
    #[error("a robot-init variation has {0} joint values; this arm has {1}")]
    ArmDim(usize, usize),
    #[error(
        "no collision-clear place in the workspace for '{0}' near {1:?} (LIBERO-PRO 2.0 stops such an instance too)"
    )]
    NoClearPlace(String, [f64; 2]),
    #[error("no collision-clear state undoes the goal atom {0} (LIBERO-PRO 2.0 stops such an instance too)")]
    NotRegressible(String),
}

/// Buffers MuJoCo fills on every controller refresh; nothing in them outlives the call, so they
/// are not part of the episode's state.
struct Scratch {
    jacp: Vec<f64>,
    jacr: Vec<f64>,
    full_m: Vec<f64>,
    gripper_ctrl: Vec<f64>,
}

/// The controller's last reading of the arm (robosuite's controller `update()`), in the arm's
/// joints. Part of the state: the first substep after a reset reuses the reading taken at the
/// reset pose (see [`EnvState::controller_stale`]).
#[derive(Clone)]
struct ArmReading {
    jac_pos: DMatrix<f64>,
    jac_ori: DMatrix<f64>,
    mass: DMatrix<f64>,
    joint_pos: Vec<f64>,
    joint_vel: Vec<f64>,
    bias: Vec<f64>,
    ee_pos: Vector3<f64>,
    ee_ori: Matrix3<f64>,
    ee_lin_vel: Vector3<f64>,
    ee_ang_vel: Vector3<f64>,
}

/// Everything a control step changes: MuJoCo's whole data (warm starts included), the
/// controller, the gripper command and the proprioception last sampled. A [`Checkpoint`] is a
/// copy of it, so an episode can be put back exactly where it was after an oracle has tried
/// actions from it.
#[derive(Clone)]
struct EnvState {
    data: MjData<Arc<MjModel>>,
    osc: OscPose,
    gripper: Gripper,
    arm: ArmReading,
    /// robosuite's controller computes its state once when it is created at reset and is only
    /// refreshed after it has run, so the first substep after `set_init_state` still sees the
    /// reset pose: that substep's goal and torques come from it. Reproduced on purpose.
    controller_stale: bool,
    proprio: Proprio,
}

impl EnvState {
    fn copy_from(&mut self, other: &EnvState) {
        other.data.copy_to(&mut self.data);
        self.osc.clone_from(&other.osc);
        self.gripper.clone_from(&other.gripper);
        self.arm.clone_from(&other.arm);
        self.controller_stale = other.controller_stale;
        self.proprio.clone_from(&other.proprio);
    }
}

/// An episode's state saved by [`Env::checkpoint`].
pub struct Checkpoint(EnvState);

/// One episode's simulation: its own copy of the compiled model (fixture placement and episode
/// variations write into it), the state, and the controller's scratch buffers.
pub struct Env {
    pub compiled: Arc<CompiledScene>,
    model: Arc<MjModel>,
    state: EnvState,
    scratch: Scratch,
    home_qpos: Vec<f64>,
    /// Camera and light poses and colours as compiled, restored at every reset because
    /// variations change them on this copy of the model.
    pristine: Pristine,
}

impl Env {
    pub fn new(compiled: Arc<CompiledScene>) -> Self {
        // Each environment owns a copy of the model: fixture placement writes body poses into it.
        let model = Arc::new(compiled.model.clone().expect("mj_copyModel succeeds"));
        let data = MjData::new(model.clone());
        let pristine = Pristine::read(model.ffi());
        let ix = &compiled.index;
        let n = ix.arm_dof.len();
        let nv = compiled.model.ffi().nv as usize;
        let spec = &compiled.scene.embodiment;
        let scratch = Scratch {
            jacp: vec![0.0; 3 * nv],
            jacr: vec![0.0; 3 * nv],
            full_m: vec![0.0; nv * nv],
            gripper_ctrl: vec![0.0; ix.gripper_act.len()],
        };
        let arm = ArmReading {
            jac_pos: DMatrix::zeros(3, n),
            jac_ori: DMatrix::zeros(3, n),
            mass: DMatrix::zeros(n, n),
            joint_pos: vec![0.0; n],
            joint_vel: vec![0.0; n],
            bias: vec![0.0; n],
            ee_pos: Vector3::zeros(),
            ee_ori: Matrix3::identity(),
            ee_lin_vel: Vector3::zeros(),
            ee_ang_vel: Vector3::zeros(),
        };
        let state = EnvState {
            data,
            osc: OscPose::new(spec.arm.home_qpos.clone(), ix.torque_low.clone(), ix.torque_high.clone()),
            gripper: Gripper::new(spec.gripper.direction.clone(), spec.gripper.speed),
            arm,
            controller_stale: false,
            proprio: Proprio::default(),
        };
        Env { home_qpos: spec.arm.home_qpos.clone(), model, state, scratch, compiled, pristine }
    }

    pub fn model(&self) -> &Arc<MjModel> {
        &self.model
    }

    /// The arm pose later resets start from (and the controller's posture target). LIBERO adds
    /// N(0, 0.02²) noise to the robot's home pose at every reset; we use the noise-free pose,
    /// and the parity tests set the noisy pose Python LIBERO drew.
    pub fn set_home(&mut self, q: &[f64]) {
        self.home_qpos.copy_from_slice(q);
    }

    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.state.data
    }

    pub fn data_mut(&mut self) -> &mut MjData<Arc<MjModel>> {
        &mut self.state.data
    }

    pub fn scene(&self) -> &Scene {
        &self.compiled.scene
    }

    pub fn proprio(&self) -> &Proprio {
        &self.state.proprio
    }

    pub(crate) fn model_ptr(&self) -> *mut mjModel {
        self.state.data.model().ffi() as *const mjModel as *mut mjModel
    }

    /// Puts fixture `k` (an index into the scene's objects) at a pose, as LIBERO writes
    /// `model.body_pos/body_quat` at reset.
    pub(super) fn set_fixture_pose(&mut self, k: usize, pos: [f64; 3], quat: [f64; 4]) {
        let body = self.compiled.index.objects[k].body;
        // SAFETY: this Env's own model copy (see `edit`).
        unsafe { edit::set_body_pose(self.model_ptr(), body, pos, quat) };
    }

    /// LIBERO's `_post_process`: a stove's burner site shows while the stove is on.
    pub(crate) fn update_visual_state(&mut self) {
        let scene = &self.compiled.scene;
        let qpos = self.state.data.qpos();
        let mut updates = Vec::new();
        for (obj, ix) in scene.objects.iter().zip(&self.compiled.index.objects) {
            if ix.visual_sites.is_empty() {
                continue;
            }
            let Some(on) = &obj.info.turnon else { continue };
            let lit = ix.joint_qpos.iter().any(|&a| on.holds(qpos[a]));
            updates.extend(ix.visual_sites.iter().map(|&s| (s, lit)));
        }
        // SAFETY: this Env's own model copy (see `edit`).
        unsafe { edit::show_sites(self.model_ptr(), &updates) };
    }

    /// Makes `q` the controller's posture target without moving the arm (LIBERO-Plus's robot-init
    /// variants as its evaluation runs them).
    pub fn set_posture_target(&mut self, q: &[f64]) {
        self.state.osc.set_posture(q);
    }

    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint(self.state.clone())
    }

    /// Back to `cp` bit for bit: MuJoCo's whole data (warm starts included), the controller and
    /// the gripper, and the site colours that follow the state.
    pub fn restore(&mut self, cp: &Checkpoint) {
        self.state.copy_from(&cp.0);
        self.update_visual_state();
    }

    pub fn forward(&mut self) {
        let model = self.model_ptr();
        // SAFETY: this Env's own model and data.
        unsafe { mj_forward(model, self.state.data.ffi_mut()) };
    }

    /// One control step: the action is checked, then 25 substeps each recompute the OSC torques
    /// from freshly forwarded kinematics and integrate. `observe` runs at substep 24 (after
    /// its integration), where LIBERO samples observations and renders cameras.
    ///
    /// robosuite's substep is `sim.forward()`, the controller, then `sim.step()`, which runs the
    /// whole forward pass again with the new controls before integrating. Here `mj_step1`
    /// computes the position and velocity stages once (kinematics, mass matrix, bias forces: all
    /// the controller reads), the controller sets `ctrl`, and `mj_step2` computes actuation,
    /// acceleration and constraints and integrates. The second pass of robosuite's way
    /// recomputes the first stages from the same qpos and qvel, and the constraint solver starts
    /// from `qacc_warmstart`, which only integration writes, so the trajectory is the same to
    /// the bit (`tests/sim.rs`, `physics_trajectories_are_bit_for_bit_those_recorded`).
    pub fn step(&mut self, action: &[f64], mut observe: impl FnMut(&mut Self)) -> Result<(), EnvError> {
        if action.len() != 7 {
            return Err(EnvError::ActionDim(action.len()));
        }
        if action.iter().any(|v| !v.is_finite()) {
            return Err(EnvError::ActionNotFinite(action.to_vec()));
        }
        let delta: [f64; 6] = std::array::from_fn(|i| action[i]);
        let model = self.model_ptr();
        let warnings_before = self.instability_warnings();
        for sub in 0..SUBSTEPS {
            // SAFETY: this Env's own model and data.
            unsafe { mj_step1(model, self.state.data.ffi_mut()) };
            if !self.state.controller_stale {
                self.load_arm_state();
            }
            self.state.controller_stale = false;
            let state = arm_state(&self.state.arm);
            if sub == 0 {
                self.state.osc.set_goal(&delta, &state);
            }
            let mut tau = [0.0; crate::sim::control::MAX_DOF];
            self.state.osc.torques(&state, &mut tau);
            let ix = &self.compiled.index;
            let ctrl = self.state.data.ctrl_mut();
            for (a, t) in ix.arm_act.iter().zip(&tau) {
                ctrl[*a] = *t;
            }
            let grip = &mut self.scratch.gripper_ctrl;
            self.state.gripper.step(action[6], &ix.gripper_ranges, grip);
            for (a, g) in ix.gripper_act.iter().zip(grip.iter()) {
                ctrl[*a] = *g;
            }
            // SAFETY: this Env's own model and data.
            unsafe { mj_step2(model, self.state.data.ffi_mut()) };
            if sub == OBSERVATION_SUBSTEP {
                self.sample_proprio();
                observe(self);
            }
        }
        self.update_visual_state();
        // MuJoCo's mj_checkPos/Vel/Acc reset the data when a value is NaN or beyond 1e10 and
        // only count a warning: without this check an exploded episode would go on from qpos0.
        let warnings = self.instability_warnings();
        if let Some(i) = (0..3).find(|&i| warnings[i] > warnings_before[i]) {
            return Err(EnvError::Unstable(["positions", "velocities", "accelerations"][i]));
        }
        Ok(())
    }

    /// MuJoCo's counts of bad positions, velocities and accelerations (`mjWARN_BADQPOS`,
    /// `BADQVEL`, `BADQACC`).
    fn instability_warnings(&self) -> [i32; 3] {
        let w = &self.state.data.ffi().warning;
        [
            w[mjtWarning::mjWARN_BADQPOS as usize].number,
            w[mjtWarning::mjWARN_BADQVEL as usize].number,
            w[mjtWarning::mjWARN_BADQACC as usize].number,
        ]
    }

    pub(crate) fn load_arm_state(&mut self) {
        let ix = &self.compiled.index;
        let model = self.state.data.model().ffi() as *const mjModel;
        let nv = self.state.data.model().ffi().nv as usize;
        let (s, w) = (&mut self.scratch, &mut self.state.arm);
        // SAFETY: buffers are 3 × nv and nv × nv as MuJoCo requires.
        unsafe {
            mj_jacSite(model, self.state.data.ffi(), s.jacp.as_mut_ptr(), s.jacr.as_mut_ptr(), ix.grip_site as i32);
            mj_fullM(model, s.full_m.as_mut_ptr(), self.state.data.ffi().qM);
        }
        let qpos = self.state.data.qpos();
        let qvel = self.state.data.qvel();
        let bias = self.state.data.qfrc_bias();
        for (c, &d) in ix.arm_dof.iter().enumerate() {
            for r in 0..3 {
                w.jac_pos[(r, c)] = s.jacp[r * nv + d];
                w.jac_ori[(r, c)] = s.jacr[r * nv + d];
            }
            for (c2, &d2) in ix.arm_dof.iter().enumerate() {
                w.mass[(c, c2)] = s.full_m[d * nv + d2];
            }
            w.joint_vel[c] = qvel[d];
            w.bias[c] = bias[d];
        }
        for (c, &a) in ix.arm_qpos.iter().enumerate() {
            w.joint_pos[c] = qpos[a];
        }
        for r in 0..3 {
            w.ee_lin_vel[r] = (0..nv).map(|d| s.jacp[r * nv + d] * qvel[d]).sum();
            w.ee_ang_vel[r] = (0..nv).map(|d| s.jacr[r * nv + d] * qvel[d]).sum();
        }
        w.ee_pos = Vector3::from(self.state.data.site_xpos()[ix.grip_site]);
        w.ee_ori = Matrix3::from_row_slice(&self.state.data.site_xmat()[ix.grip_site]);
    }
}

impl Env {
    /// The arm's Jacobians, mass matrix and grip-site pose from the current kinematics (after
    /// [`Env::forward`]), as the controller reads them.
    pub(crate) fn read_arm(&mut self) -> ArmState<'_> {
        self.load_arm_state();
        arm_state(&self.state.arm)
    }
}

/// The controller's view of the arm, from the reading `load_arm_state` took.
fn arm_state(w: &ArmReading) -> ArmState<'_> {
    ArmState {
        ee_pos: w.ee_pos,
        ee_ori: w.ee_ori,
        ee_lin_vel: w.ee_lin_vel,
        ee_ang_vel: w.ee_ang_vel,
        jac_pos: &w.jac_pos,
        jac_ori: &w.jac_ori,
        mass: &w.mass,
        joint_pos: &w.joint_pos,
        joint_vel: &w.joint_vel,
        bias: &w.bias,
    }
}

impl Env {
    pub(crate) fn sample_proprio(&mut self) {
        let ix = &self.compiled.index;
        let qpos = self.state.data.qpos();
        let qvel = self.state.data.qvel();
        let p = &mut self.state.proprio;
        p.joint_pos = ix.arm_qpos.iter().map(|&a| qpos[a]).collect();
        p.joint_vel = ix.arm_dof.iter().map(|&a| qvel[a]).collect();
        p.gripper_qpos = ix.gripper_qpos.iter().map(|&a| qpos[a]).collect();
        p.gripper_qvel = ix.gripper_dof.iter().map(|&a| qvel[a]).collect();
        p.eef_pos = self.state.data.site_xpos()[ix.grip_site];
        p.eef_quat = self.state.data.xquat()[ix.hand_body];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::fixture;

    const PUSH: [f64; 7] = [0.3, -0.2, 0.1, 0.0, 0.0, 0.2, 1.0];

    fn qpos(env: &Env) -> Vec<f64> {
        env.data().qpos().to_vec()
    }

    #[test]
    fn restore_puts_the_episode_back_bit_for_bit() {
        let mut env = fixture::env(0.0);
        for _ in 0..3 {
            env.step(&PUSH, |_| {}).unwrap();
        }
        let cp = env.checkpoint();
        let mut first = Vec::new();
        for _ in 0..5 {
            env.step(&PUSH, |_| {}).unwrap();
            first.push((qpos(&env), env.proprio().clone()));
        }
        // Something else happens in between (an oracle tries other actions) ...
        for _ in 0..4 {
            env.step(&[-0.5, 0.5, 0.0, 0.1, 0.0, 0.0, -1.0], |_| {}).unwrap();
        }
        env.restore(&cp);
        // ... and the same actions from the checkpoint give the same states.
        for (q, p) in &first {
            env.step(&PUSH, |_| {}).unwrap();
            assert_eq!((&qpos(&env), env.proprio()), (q, p));
        }
    }

    #[test]
    fn the_first_step_after_a_reset_uses_the_reset_pose() {
        // A reset right after a checkpoint restore must not keep the restored controller state:
        // two resets then one step each give the same state.
        let mut a = fixture::env(0.0);
        a.step(&PUSH, |_| {}).unwrap();
        let mut b = fixture::env(0.0);
        a.reset_to_state(
            &fixture::states(0.0),
            0,
            &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0),
        )
        .unwrap();
        a.step(&PUSH, |_| {}).unwrap();
        b.step(&PUSH, |_| {}).unwrap();
        assert_eq!(qpos(&a), qpos(&b));
    }

    #[test]
    fn a_simulation_that_blows_up_is_an_error() {
        let mut env = fixture::env(0.0);
        let (_, dof) = env.compiled.index.objects[0].free.unwrap();
        env.data_mut().qvel_mut()[dof] = 1e12;
        let err = env.step(&PUSH, |_| {}).unwrap_err();
        assert!(matches!(err, EnvError::Unstable(_)), "{err}");
        // A sane episode never warns.
        let mut fine = fixture::env(0.0);
        for _ in 0..20 {
            fine.step(&PUSH, |_| {}).unwrap();
        }
    }

    #[test]
    fn stored_states_load_by_joint_name_and_bad_actions_are_refused() {
        let mut env = fixture::env(0.1);
        let (bowl, _) = env.object_pose("bowl_1").unwrap();
        assert_eq!(bowl, [0.6, 0.25, 0.835]);
        assert_eq!(env.proprio().joint_pos, [0.0, 0.6, -0.9], "the arm starts at its home pose");
        assert!(matches!(env.step(&[0.0; 6], |_| {}), Err(EnvError::ActionDim(6))));
        assert!(matches!(env.step(&[f64::NAN; 7], |_| {}), Err(EnvError::ActionNotFinite(_))));
        let wrong = crate::sim::init_states::InitStates::from_rows(std::path::Path::new("short.npz"), &[vec![0.0; 10]]);
        let err = env
            .reset_to_state(&wrong, 0, &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0))
            .unwrap_err()
            .to_string();
        assert!(err.contains("init states have 10 values per row, but this scene needs 47"), "{err}");
    }
}
