//! `calibrate`: a new embodiment's home arm pose, solved so that its grip site starts where the
//! Panda's does (position and orientation), by damped least squares on the arm's Jacobian.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::sim::control::orientation_error;
use crate::sim::env::Env;

/// The solved joints and the remaining position (m) and orientation (rad) errors.
pub struct Solution {
    pub joints: Vec<f64>,
    pub position_error: f64,
    pub orientation_error: f64,
}

/// Arm joints that put the grip site of `env` at `pos` with row-major rotation `mat`, starting
/// from `start`. The environment is left at the solution.
pub fn solve_arm_ik(env: &mut Env, pos: [f64; 3], mat: [f64; 9], start: &[f64]) -> Solution {
    let (arm_qpos, n) = (env.compiled.index.arm_qpos.clone(), env.compiled.index.arm_qpos.len());
    let target_ori = Matrix3::from_row_slice(&mat);
    let mut q = start.to_vec();
    let mut errs = (f64::INFINITY, f64::INFINITY);
    for _ in 0..500 {
        for (a, v) in arm_qpos.iter().zip(&q) {
            env.data_mut().qpos_mut()[*a] = *v;
        }
        env.forward();
        let w = env.read_arm();
        let e_pos = Vector3::from(pos) - w.ee_pos;
        let e_ori = orientation_error(&target_ori, &w.ee_ori);
        errs = (e_pos.norm(), e_ori.norm());
        if errs.0 < 1e-7 && errs.1 < 1e-7 {
            break;
        }
        let mut j = DMatrix::<f64>::zeros(6, n);
        j.rows_mut(0, 3).copy_from(w.jac_pos);
        j.rows_mut(3, 3).copy_from(w.jac_ori);
        let e = DVector::from_iterator(6, e_pos.iter().chain(e_ori.iter()).copied());
        let damped = &j * j.transpose() + DMatrix::<f64>::identity(6, 6) * 1e-4;
        let Some(inv) = damped.try_inverse() else { break };
        let dq = j.transpose() * inv * e;
        for (qi, d) in q.iter_mut().zip(dq.iter()) {
            *qi += d.clamp(-0.2, 0.2);
        }
    }
    Solution { joints: q, position_error: errs.0, orientation_error: errs.1 }
}
