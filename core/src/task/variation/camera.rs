//! LIBERO-Plus's camera variation as a pose change: its orbit, scale and in-place turn, each
//! step rounded as its Python rounds it, and the quaternion then normalised as MuJoCo's compiler
//! normalises the one LIBERO-Plus writes into the XML.

use super::CameraView;

pub(super) fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// Quaternion product `a ⊗ b`, `[w, x, y, z]`, with `b` normalised first: LIBERO-Plus composes
/// through SciPy's `Rotation.from_quat`, which normalises the (rounded) quaternion it is given.
fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let norm = b.iter().map(|x| x * x).sum::<f64>().sqrt();
    let b = b.map(|x| x / norm);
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

/// MuJoCo's compiler on a quaternion read from XML (`mjuu_normvec(quat, 4)`, `user_util.cc`):
/// divided by its norm unless that is within `mjEPS` (1e-14) of 1. LIBERO-Plus's quaternions are
/// rounded to 4 decimals, so their norm is off by up to 4e-4, which left uncorrected makes the
/// camera frame a non-rotation by as much.
fn normalized_as_compiled(quat: [f64; 4]) -> [f64; 4] {
    const MJ_EPS: f64 = 1e-14;
    let norm2: f64 = quat.iter().map(|x| x * x).sum();
    if norm2 < MJ_EPS {
        return quat;
    }
    let norm = norm2.sqrt();
    if (norm - 1.0).abs() > MJ_EPS { quat.map(|x| x / norm) } else { quat }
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
            (pos, quat) = round_pose(
                [r[0] + Self::PIVOT[0], r[1] + Self::PIVOT[1], r[2] + Self::PIVOT[2]],
                qmul(axis_quat(1, -self.vertical), quat),
            );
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

    /// The pose the compiled model holds: [`CameraView::apply`]'s, written into the XML as
    /// LIBERO-Plus's `set_camera` does, with its quaternion normalised by the compiler.
    pub fn compiled_pose(&self, pos: [f64; 3], quat: [f64; 4]) -> ([f64; 3], [f64; 4]) {
        let (pos, quat) = self.apply(pos, quat);
        (pos, normalized_as_compiled(quat))
    }
}
