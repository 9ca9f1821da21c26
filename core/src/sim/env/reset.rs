//! Starting an episode: robosuite's `reset()` (home pose, controller goal and posture,
//! fixtures placed), then LIBERO's stored init state or a sampled layout; and the arm set to a
//! LIBERO-Plus robot-init pose.

use mujoco_rs::mujoco_c::mj_resetData;
use mujoco_rs::prelude::*;
use rand::Rng;

use super::{Env, EnvError, arm_state};
use crate::sim::compiled::id_of;
use crate::sim::init_states::InitStates;

impl Env {
    /// Starts an episode from LIBERO's stored state `row` of `states`, as `env.reset()` followed
    /// by `env.set_init_state(state)` does: the robot is put at its home pose (where the
    /// controller takes its posture and initial goal), fixtures are placed from `rng`, then
    /// time, qpos and qvel are overwritten from the state.
    pub fn reset_to_state(&mut self, states: &InitStates, row: usize, rng: &mut impl Rng) -> Result<(), EnvError> {
        let ix = &self.compiled.index;
        let expected = 1 + ix.libero_nq + ix.libero_nv;
        if states.cols != expected {
            return Err(EnvError::InitLayout {
                file: states.file.display().to_string(),
                found: states.cols,
                expected,
                nq: ix.libero_nq,
                nv: ix.libero_nv,
            });
        }
        let state = states.row(row)?;
        let fixtures = crate::sim::placement::sample_fixtures(&self.compiled.scene, rng);
        self.reset_home(&fixtures);
        let ix = &self.compiled.index;
        let (qpos_l, qvel_l) = (&state[1..1 + ix.libero_nq], &state[1 + ix.libero_nq..]);
        self.state.data.set_time(state[0]);
        let qpos = self.state.data.qpos_mut();
        for &(ours, theirs, w) in &ix.qpos_map {
            qpos[ours..ours + w].copy_from_slice(&qpos_l[theirs..theirs + w]);
        }
        let qvel = self.state.data.qvel_mut();
        for &(ours, theirs, w) in &ix.qvel_map {
            qvel[ours..ours + w].copy_from_slice(&qvel_l[theirs..theirs + w]);
        }
        self.forward();
        self.update_visual_state();
        self.sample_proprio();
        Ok(())
    }

    /// Starts an episode from a layout drawn by LIBERO's placement samplers instead of a stored
    /// init state (for scenes that have none).
    pub fn reset_sampled(&mut self, rng: &mut impl Rng) -> Result<(), EnvError> {
        let layout = crate::sim::placement::sample_layout(&self.compiled.scene, rng)?;
        self.reset_home(&layout.fixtures);
        for setting in &layout.joints {
            for j in &setting.joints {
                let id = id_of(&self.model, MjtObj::mjOBJ_JOINT, j).expect("scene joints exist in the model");
                let qa = self.model.jnt_qposadr()[id] as usize;
                self.state.data.qpos_mut()[qa] = setting.value;
            }
        }
        for p in &layout.objects {
            let (qa, _) = self.compiled.index.objects[p.object].free.expect("sampled objects are movable");
            let qpos = self.state.data.qpos_mut();
            qpos[qa..qa + 3].copy_from_slice(&p.pos);
            qpos[qa + 3..qa + 7].copy_from_slice(&p.quat);
        }
        self.forward();
        self.update_visual_state();
        self.sample_proprio();
        Ok(())
    }

    /// robosuite's `reset()`: zeroed state, robot at its home configuration, controller goal and
    /// posture at that pose, gripper command at zero, fixtures placed.
    fn reset_home(&mut self, fixtures: &[crate::sim::placement::Placement]) {
        let model = self.model_ptr();
        // SAFETY: plain MuJoCo calls on this Env's own model and data.
        unsafe { mj_resetData(model, self.state.data.ffi_mut()) };
        // SAFETY: see `Pristine`.
        self.pristine.restore(unsafe { &*model });
        let compiled = self.compiled.clone();
        let (spec, ix) = (&compiled.scene.embodiment, &compiled.index);
        let qpos = self.state.data.qpos_mut();
        for (a, q) in ix.arm_qpos.iter().zip(&self.home_qpos) {
            qpos[*a] = *q;
        }
        for (a, q) in ix.gripper_qpos.iter().zip(&spec.gripper.home_qpos) {
            qpos[*a] = *q;
        }
        for f in fixtures {
            self.set_fixture_pose(f.object, f.pos, f.quat);
        }
        self.forward();
        self.state.gripper.reset();
        let home = self.home_qpos.clone();
        self.state.osc.set_posture(&home);
        self.load_arm_state();
        self.state.osc.hold(&arm_state(&self.state.arm));
        self.state.controller_stale = true;
        self.sample_proprio();
    }

    /// Sets the arm joints (LIBERO-Plus robot-init variants) with zero velocity and makes them
    /// the controller's posture target.
    pub fn set_arm_joints(&mut self, q: &[f64]) {
        let ix = &self.compiled.index;
        for (a, v) in ix.arm_qpos.iter().zip(q) {
            self.state.data.qpos_mut()[*a] = *v;
        }
        for d in &ix.arm_dof {
            self.state.data.qvel_mut()[*d] = 0.0;
        }
        self.forward();
        self.state.osc.set_posture(q);
        self.refresh_arm();
    }

    /// After the arm's joints were written: the controller holds the new pose, and the
    /// proprioception reads it.
    pub(crate) fn refresh_arm(&mut self) {
        self.load_arm_state();
        self.state.osc.hold(&arm_state(&self.state.arm));
        self.state.controller_stale = true;
        self.sample_proprio();
    }
}
