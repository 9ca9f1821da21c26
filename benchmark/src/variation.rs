//! Variations of a base task, as data: LIBERO-Plus camera viewpoints and robot initial states,
//! and instruction paraphrases. Each is applied when an episode starts, on the environment's own
//! model copy, so the compiled scene is shared by all variants.

use serde::{Deserialize, Serialize};

use crate::env::{Env, EnvError};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Variation {
    /// LIBERO-Plus's agentview perturbation (`view_H_V_S_R_P`), in degrees and a distance scale.
    Camera(CameraView),
    /// LIBERO-Plus's perturbed arm start (`initstate_K`): the arm joints, set after the init state
    /// is loaded, with the controller's posture target moved there too.
    RobotInit(RobotInit),
    /// A paraphrased instruction (LIBERO-PRO's Language perturbation).
    Language { instruction: String },
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraView {
    /// Orbit about the world z axis through the origin (H).
    pub horizontal: f64,
    /// Orbit about the axis parallel to y through (0, 0, 0.8) (V).
    pub vertical: f64,
    /// Distance to (0, 0, 0.8), as a factor (S / 100).
    pub scale: f64,
    /// In-place yaw of the camera orientation about world z (R).
    pub yaw: f64,
    /// In-place pitch of the camera orientation about world y (P).
    pub pitch: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotInit {
    /// LIBERO-Plus's `initstate_K` index, for reference.
    pub index: Option<u32>,
    pub joints: Vec<f64>,
}

fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// Quaternion product `a ⊗ b`, `[w, x, y, z]`.
fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn axis_quat(axis: usize, deg: f64) -> [f64; 4] {
    let h = deg.to_radians() / 2.0;
    let mut q = [h.cos(), 0.0, 0.0, 0.0];
    q[1 + axis] = h.sin();
    q
}

fn rotate(v: [f64; 3], axis: usize, deg: f64) -> [f64; 3] {
    let (s, c) = deg.to_radians().sin_cos();
    match axis {
        1 => [c * v[0] + s * v[2], v[1], -s * v[0] + c * v[2]],
        _ => [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]],
    }
}

fn round_pose(pos: [f64; 3], quat: [f64; 4]) -> ([f64; 3], [f64; 4]) {
    (pos.map(round4), quat.map(round4))
}

impl CameraView {
    const PIVOT: [f64; 3] = [0.0, 0.0, 0.8];

    /// LIBERO-Plus's `_setup_camera`: orbit (V about the pivot line, then H about world z),
    /// scale the distance to the pivot, then turn the orientation in place; every intermediate
    /// result rounded to 4 decimals as LIBERO-Plus does.
    pub fn apply(&self, pos: [f64; 3], quat: [f64; 4]) -> ([f64; 3], [f64; 4]) {
        let (mut pos, mut quat) = (pos, quat);
        if self.vertical != 0.0 {
            let rel = [pos[0] - Self::PIVOT[0], pos[1] - Self::PIVOT[1], pos[2] - Self::PIVOT[2]];
            let r = rotate(rel, 1, -self.vertical);
            (pos, quat) = round_pose([r[0] + Self::PIVOT[0], r[1] + Self::PIVOT[1], r[2] + Self::PIVOT[2]], qmul(axis_quat(1, -self.vertical), quat));
        }
        (pos, quat) = round_pose(rotate(pos, 2, self.horizontal), qmul(axis_quat(2, self.horizontal), quat));
        if self.scale != 1.0 {
            let p: [f64; 3] = std::array::from_fn(|i| Self::PIVOT[i] + self.scale * (pos[i] - Self::PIVOT[i]));
            (pos, quat) = round_pose(p, quat);
        }
        if self.yaw != 0.0 {
            (pos, quat) = round_pose(pos, qmul(axis_quat(2, self.yaw), quat));
        }
        if self.pitch != 0.0 {
            (pos, quat) = round_pose(pos, qmul(axis_quat(1, -self.pitch), quat));
        }
        (pos, quat)
    }
}

impl Variation {
    /// Applies the variation to an episode that has just been reset.
    pub fn apply(&self, env: &mut Env) -> Result<(), EnvError> {
        match self {
            Variation::Camera(view) => {
                let class = env.scene().class;
                let (_, pos, quat) = class.cameras.iter().find(|(n, _, _)| *n == "agentview").expect("every problem class sets agentview");
                let (p, q) = view.apply(*pos, *quat);
                env.set_camera_pose("agentview", p, q)
            }
            Variation::RobotInit(r) => {
                if r.joints.len() != env.compiled.index.arm_qpos.len() {
                    return Err(EnvError::ArmDim(r.joints.len(), env.compiled.index.arm_qpos.len()));
                }
                env.set_arm_joints(&r.joints);
                Ok(())
            }
            Variation::Language { .. } => Ok(()),
        }
    }

    /// The instruction a policy receives under this variation, if it changes it.
    pub fn instruction(&self) -> Option<&str> {
        match self {
            Variation::Language { instruction } => Some(instruction),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KITCHEN: ([f64; 3], [f64; 4]) = ([0.6586131746834771, 0.0, 1.6103500240372423], [0.6380177736282349, 0.3048497438430786, 0.30484986305236816, 0.6380177736282349]);
    const LIVING: ([f64; 3], [f64; 4]) = ([0.6065773716836134, 0.0, 0.96], [0.6182166934013367, 0.3432307541370392, 0.3432314395904541, 0.6182177066802979]);

    fn view(h: f64, v: f64, s: f64, r: f64, p: f64) -> CameraView {
        CameraView { horizontal: h, vertical: v, scale: s, yaw: r, pitch: p }
    }

    #[test]
    fn camera_matches_libero_plus_examples() {
        // shared/research: view_0_0_141 moves the living-room agentview to (0.8553, 0, 1.0256).
        let (p, q) = view(0.0, 0.0, 1.41, 0.0, 0.0).apply(LIVING.0, LIVING.1);
        assert_eq!(p, [0.8553, 0.0, 1.0256]);
        assert_eq!(q, LIVING.1.map(round4));
        // Kitchen: H = 60 → (0.329, 0.570, 1.610); S = 2 → (1.317, 0, 2.421); V = 15, H = 42 → (0.317, 0.285, 1.753).
        let close = |a: [f64; 3], b: [f64; 3]| (0..3).all(|i| (a[i] - b[i]).abs() < 6e-4);
        assert!(close(view(60.0, 0.0, 1.0, 0.0, 0.0).apply(KITCHEN.0, KITCHEN.1).0, [0.329, 0.570, 1.610]));
        assert!(close(view(0.0, 0.0, 2.0, 0.0, 0.0).apply(KITCHEN.0, KITCHEN.1).0, [1.317, 0.0, 2.421]));
        let (p, q) = view(42.0, 15.0, 1.0, 0.0, 0.0).apply(KITCHEN.0, KITCHEN.1);
        assert!(close(p, [0.317, 0.285, 1.753]), "{p:?}");
        // The look direction (camera -z) steepens from z ≈ -0.63 to ≈ -0.81.
        let look_z = |q: [f64; 4]| -(1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]));
        assert!((look_z(KITCHEN.1) + 0.63).abs() < 0.01 && (look_z(q) + 0.81).abs() < 0.01, "{}", look_z(q));
    }

    #[test]
    fn in_place_turns_keep_the_position() {
        let (p, q) = view(0.0, 0.0, 1.0, 10.0, -6.0).apply(LIVING.0, LIVING.1);
        assert_eq!(p, LIVING.0.map(round4));
        assert_ne!(q, LIVING.1.map(round4));
        let norm: f64 = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-3);
    }

    #[test]
    fn variations_read_from_toml() {
        #[derive(Deserialize)]
        struct F {
            v: Vec<Variation>,
        }
        let f: F = toml::from_str(
            r#"v = [{ camera = { horizontal = 61.0, vertical = 15.0, scale = 1.0, yaw = 0.0, pitch = 0.0 } },
                    { robot_init = { index = 312, joints = [0, 0, 0, 0, 0, 0, 0] } },
                    { language = { instruction = "Put it there" } }]"#,
        )
        .unwrap();
        assert!(matches!(f.v[0], Variation::Camera(CameraView { horizontal: 61.0, .. })));
        assert_eq!(f.v[2].instruction(), Some("Put it there"));
        assert!(toml::from_str::<F>("v = [{ zoom = { x = 1 } }]").is_err());
    }
}
