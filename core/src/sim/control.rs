//! robosuite 1.4's `OSC_POSE` controller as LIBERO configures it, for any arm, plus LIBERO's
//! sign-integrated gripper command.
//!
//! Configuration (robosuite `controllers/config/osc_pose.json`): kp 150, damping ratio 1, fixed
//! impedance, delta actions scaled from [-1, 1] to ±0.05 m and ±0.5 rad, position and
//! orientation decoupled, no interpolation, null-space posture gain 10.

use nalgebra::{DMatrix, Matrix3, Rotation3, SMatrix, SVector, Unit, Vector3};

/// The most arm joints the controller handles (the Panda has 7).
pub const MAX_DOF: usize = 7;

pub const KP: f64 = 150.0;
pub const DAMPING_RATIO: f64 = 1.0;
pub const POS_LIMIT: f64 = 0.05;
pub const ORI_LIMIT: f64 = 0.5;
pub const NULLSPACE_KP: f64 = 10.0;

/// The robot state one control evaluation needs, in the arm's own dof order.
pub struct ArmState<'a> {
    pub ee_pos: Vector3<f64>,
    /// Grip-site orientation, world frame.
    pub ee_ori: Matrix3<f64>,
    pub ee_lin_vel: Vector3<f64>,
    pub ee_ang_vel: Vector3<f64>,
    /// 3 × n position and rotation Jacobians of the grip site over the arm dofs.
    pub jac_pos: &'a DMatrix<f64>,
    pub jac_ori: &'a DMatrix<f64>,
    /// n × n joint-space inertia of the arm dofs.
    pub mass: &'a DMatrix<f64>,
    pub joint_pos: &'a [f64],
    pub joint_vel: &'a [f64],
    /// Gravity, Coriolis and centrifugal forces on the arm dofs (`qfrc_bias`).
    pub bias: &'a [f64],
}

/// Operational-space pose controller with robosuite's goal semantics.
#[derive(Debug, Clone)]
pub struct OscPose {
    goal_pos: Vector3<f64>,
    goal_ori: Matrix3<f64>,
    /// Joint posture the null-space term pulls towards (robosuite's `initial_joint`).
    posture: Vec<f64>,
    torque_low: Vec<f64>,
    torque_high: Vec<f64>,
}

impl OscPose {
    pub fn new(posture: Vec<f64>, torque_low: Vec<f64>, torque_high: Vec<f64>) -> Self {
        OscPose { goal_pos: Vector3::zeros(), goal_ori: Matrix3::identity(), posture, torque_low, torque_high }
    }

    pub fn set_posture(&mut self, posture: &[f64]) {
        self.posture.copy_from_slice(posture);
    }

    /// `set_goal` with a delta action: the goal is the current pose moved by the clipped and
    /// scaled delta; the orientation goal is only replaced when the rotation part is non-zero.
    pub fn set_goal(&mut self, delta: &[f64; 6], state: &ArmState) {
        let d: [f64; 6] = std::array::from_fn(|i| {
            let limit = if i < 3 { POS_LIMIT } else { ORI_LIMIT };
            delta[i].clamp(-1.0, 1.0) * limit
        });
        let rot = Vector3::new(d[3], d[4], d[5]);
        // math.isclose(x, 0.0) with default tolerances is true only for exact zeros.
        if rot.iter().any(|v| *v != 0.0) {
            self.goal_ori = axis_angle_matrix(&rot) * state.ee_ori;
        }
        self.goal_pos = state.ee_pos + Vector3::new(d[0], d[1], d[2]);
    }

    /// The goal orientation right after a reset: robosuite's controller starts from the pose it
    /// was created at, so the first non-rotating action keeps the current orientation.
    pub fn hold(&mut self, state: &ArmState) {
        self.goal_pos = state.ee_pos;
        self.goal_ori = state.ee_ori;
    }

    /// Arm torques for this substep, clipped to the actuators' ranges, written into `out`.
    ///
    /// Computed on fixed-size matrices padded to [`MAX_DOF`] so the substep loop does not
    /// allocate: padded joints get unit inertia and zero Jacobian columns, which leaves the
    /// real joints' torques unchanged.
    pub fn torques(&self, state: &ArmState, out: &mut [f64]) {
        let n = state.joint_pos.len();
        assert!(n <= MAX_DOF, "arms have at most {MAX_DOF} joints");
        let kp = if super::fault::active(super::fault::Fault::ControllerGain) { 1.5 * KP } else { KP };
        let kd = 2.0 * kp.sqrt() * DAMPING_RATIO;
        let force = (self.goal_pos - state.ee_pos) * kp - state.ee_lin_vel * kd;
        let ori_err = orientation_error(&self.goal_ori, &state.ee_ori);
        let torque = ori_err * kp - state.ee_ang_vel * kd;

        let mut mass = SMatrix::<f64, MAX_DOF, MAX_DOF>::identity();
        let mut j_full = SMatrix::<f64, 6, MAX_DOF>::zeros();
        for c in 0..n {
            for r in 0..n {
                mass[(r, c)] = state.mass[(r, c)];
            }
            for r in 0..3 {
                j_full[(r, c)] = state.jac_pos[(r, c)];
                j_full[(r + 3, c)] = state.jac_ori[(r, c)];
            }
        }
        let m_inv = mass.try_inverse().unwrap_or_else(|| pinv_dof(&mass));
        let (j_pos, j_ori) = (j_full.fixed_rows::<3>(0).into_owned(), j_full.fixed_rows::<3>(3).into_owned());
        let lambda_full = pinv6(&(j_full * m_inv * j_full.transpose()));
        let lambda_pos = pinv3(&(j_pos * m_inv * j_pos.transpose()));
        let lambda_ori = pinv3(&(j_ori * m_inv * j_ori.transpose()));

        let f = lambda_pos * force;
        let t = lambda_ori * torque;
        let wrench = SVector::<f64, 6>::new(f[0], f[1], f[2], t[0], t[1], t[2]);
        let mut bias = SVector::<f64, MAX_DOF>::zeros();
        let mut posture_acc = SVector::<f64, MAX_DOF>::zeros();
        let kv = NULLSPACE_KP.sqrt() * 2.0;
        for i in 0..n {
            bias[i] = state.bias[i];
            posture_acc[i] = NULLSPACE_KP * (self.posture[i] - state.joint_pos[i]) - kv * state.joint_vel[i];
        }
        let jbar = m_inv * j_full.transpose() * lambda_full;
        let nullspace = SMatrix::<f64, MAX_DOF, MAX_DOF>::identity() - jbar * j_full;
        let tau = j_full.transpose() * wrench + bias + nullspace.transpose() * (mass * posture_acc);
        for i in 0..n {
            out[i] = tau[i].clamp(self.torque_low[i], self.torque_high[i]);
        }
    }
}

/// numpy's `pinv` (singular values below 1e-15 × the largest are dropped), per matrix size.
macro_rules! pinv_fn {
    ($name:ident, $n:expr) => {
        fn $name(m: &SMatrix<f64, $n, $n>) -> SMatrix<f64, $n, $n> {
            let svd = m.svd(true, true);
            let max = svd.singular_values.max();
            svd.pseudo_inverse(1e-15 * max).expect("SVD computed with U and V")
        }
    };
}
pinv_fn!(pinv3, 3);
pinv_fn!(pinv6, 6);
pinv_fn!(pinv_dof, MAX_DOF);

/// robosuite's `orientation_error`: half the sum of column cross products.
pub fn orientation_error(desired: &Matrix3<f64>, current: &Matrix3<f64>) -> Vector3<f64> {
    let mut e = Vector3::zeros();
    for c in 0..3 {
        e += current.column(c).cross(&desired.column(c));
    }
    e * 0.5
}

fn axis_angle_matrix(v: &Vector3<f64>) -> Matrix3<f64> {
    let angle = v.norm();
    if angle < 1e-12 {
        return Matrix3::identity();
    }
    *Rotation3::from_axis_angle(&Unit::new_normalize(*v), angle).matrix()
}

/// LIBERO's gripper command state (`PandaGripper.format_action` and robosuite's `grip_action`).
#[derive(Debug, Clone)]
pub struct Gripper {
    state: Vec<f64>,
    direction: Vec<f64>,
    speed: f64,
}

impl Gripper {
    pub fn new(direction: Vec<f64>, speed: f64) -> Self {
        Gripper { state: vec![0.0; direction.len()], direction, speed }
    }

    pub fn reset(&mut self) {
        self.state.iter_mut().for_each(|s| *s = 0.0);
    }

    /// Advances the internal command by one substep and writes one control per actuator, each
    /// mapped from [-1, 1] onto its `(low, high)` range.
    pub fn step(&mut self, command: f64, ranges: &[(f64, f64)], ctrl: &mut [f64]) {
        let sign = if command > 0.0 {
            1.0
        } else if command < 0.0 {
            -1.0
        } else {
            0.0
        };
        for ((s, d), (c, (lo, hi))) in self.state.iter_mut().zip(&self.direction).zip(ctrl.iter_mut().zip(ranges)) {
            *s = (*s + d * self.speed * sign).clamp(-1.0, 1.0);
            *c = 0.5 * (hi + lo) + 0.5 * (hi - lo) * *s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_error_is_zero_at_goal_and_points_along_the_rotation_axis() {
        let r = Matrix3::identity();
        assert_eq!(orientation_error(&r, &r), Vector3::zeros());
        let goal = axis_angle_matrix(&Vector3::new(0.0, 0.0, 0.1));
        let e = orientation_error(&goal, &r);
        assert!(e.x.abs() < 1e-12 && e.y.abs() < 1e-12 && (e.z - 0.1f64.sin()).abs() < 1e-12);
    }

    #[test]
    fn gripper_takes_100_substeps_to_saturate() {
        let mut g = Gripper::new(vec![-1.0, 1.0], 0.01);
        let ranges = [(0.0, 0.04), (-0.04, 0.0)];
        let mut last = [0.0; 2];
        for _ in 0..100 {
            g.step(-1.0, &ranges, &mut last);
        }
        assert!((last[0] - 0.04).abs() < 1e-12 && (last[1] + 0.04).abs() < 1e-12, "{last:?}");
        let mut after = [0.0; 2];
        g.step(-1.0, &ranges, &mut after);
        assert_eq!(after, last);
    }
}
