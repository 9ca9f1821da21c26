//! Episode variations applied to an episode that has just been reset, as LIBERO-PRO and
//! LIBERO-Plus apply them: on the episode's own model copy (camera pose, lights) or its state
//! (robot init, swap, position). Sensor noise acts on images and a paraphrase on the
//! instruction, so both are left to the episode start (`run::start`); a Layout decides how the
//! episode resets.

use crate::sim::edit;
use crate::sim::env::{Env, EnvError};
use crate::task::EpisodeVariation;
use crate::task::variation::RobotInitMode;

impl Env {
    /// Applies `variation`; `robot_init` says how a robot-init variation starts the arm.
    pub fn apply(&mut self, variation: &EpisodeVariation, robot_init: RobotInitMode) -> Result<(), EnvError> {
        match variation {
            EpisodeVariation::Camera(view) => {
                let class = self.scene().class;
                let (_, pos, quat) = class
                    .cameras
                    .iter()
                    .find(|(n, _, _)| *n == "agentview")
                    .expect("every problem class sets agentview");
                let (p, q) = view.compiled_pose(*pos, *quat);
                // SAFETY: this Env's own model copy (see `edit`).
                unsafe { edit::set_camera_pose(self.model_ptr(), self.compiled.index.agentview_camera, p, q) };
                self.forward();
                Ok(())
            }
            EpisodeVariation::RobotInit(r) => {
                let n = self.compiled.index.arm_qpos.len();
                if r.joints.len() != n {
                    return Err(EnvError::ArmDim(r.joints.len(), n));
                }
                match robot_init {
                    RobotInitMode::Perturbed => self.set_arm_joints(&r.joints),
                    RobotInitMode::AsLiberoPlusRuns => self.set_posture_target(&r.joints),
                }
                Ok(())
            }
            EpisodeVariation::Swap { a, b } => {
                let (pa, pb) = (self.object_pose(a)?, self.object_pose(b)?);
                self.set_object_pose(a, [pb.0[0], pb.0[1], pa.0[2]], pa.1)?;
                self.set_object_pose(b, [pa.0[0], pa.0[1], pb.0[2]], pb.1)
            }
            EpisodeVariation::Position { object, dx, dy } => {
                let (p, q) = self.object_pose(object)?;
                self.set_object_pose(object, [p[0] + dx, p[1] + dy, p[2]], q)
            }
            EpisodeVariation::Light(light) => {
                // SAFETY: this Env's own model copy (see `edit`).
                unsafe { edit::scale_lights(self.model_ptr(), light.intensity, light.color, light.offset) };
                self.forward();
                Ok(())
            }
            // Applied by the episode's own parts: the renderer, the prompt, the reset, the loop.
            EpisodeVariation::SensorNoise(_)
            | EpisodeVariation::Language { .. }
            | EpisodeVariation::Layout
            | EpisodeVariation::Perturbation(_) => Ok(()),
        }
    }
}
