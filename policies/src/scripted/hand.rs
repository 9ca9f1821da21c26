//! The gripper as the expert sees it and steers it: pose from the keypoints, and the OSC_POSE
//! action that moves it towards a target pose.

use libero_interface::{PolicyError, World};
use nalgebra::Rotation3;

use super::geometry::{V3, v};

/// OSC_POSE's action scale: one unit of action moves the goal by this much.
pub(super) const POS_SCALE: f64 = 0.05;

pub(super) const ROT_SCALE: f64 = 0.5;

/// The gripper's current frame as the expert steers it.
pub(super) struct Hand {
    pub(super) pos: V3,
    /// Unit vector from palm to fingertips.
    pub(super) approach: V3,
    /// The closing axis (between the fingertips) projected onto the horizontal, and unprojected.
    pub(super) closing: V3,
    pub(super) closing3: V3,
    /// The two fingertips, what an object is held between.
    pub(super) fingertips: [V3; 2],
}

pub(super) fn hand(world: &World) -> Result<Hand, PolicyError> {
    let kp = |n: &str| {
        world.keypoints.get(n).map(|p| v(*p)).ok_or_else(|| {
            PolicyError::Failed(format!("the embodiment has no '{n}' keypoint, which the scripted expert steers by"))
        })
    };
    let (left, right, palm) = (kp("left_fingertip")?, kp("right_fingertip")?, kp("palm")?);
    let pos = v(world.grip.pos);
    let closing3 = (left - right).normalize();
    let closing = V3::new(closing3.x, closing3.y, 0.0).try_normalize(1e-9).unwrap_or(V3::y());
    Ok(Hand { pos, approach: (pos - palm).normalize(), closing, closing3, fingertips: [left, right] })
}

/// Angle that turns horizontal direction `from` onto `to` about +z, modulo π (a parallel gripper
/// is symmetric), in (-π/2, π/2].
pub(super) fn yaw_between(from: &V3, to: &V3) -> f64 {
    let a = to.y.atan2(to.x) - from.y.atan2(from.x);
    let mut a = a.rem_euclid(std::f64::consts::PI);
    if a > std::f64::consts::FRAC_PI_2 {
        a -= std::f64::consts::PI;
    }
    a
}

/// The rotation (world axis × angle) that turns the hand's frame onto one whose fingers point
/// along `approach` and close along `closing` (either sign: the gripper is symmetric).
pub(super) fn orientation_error(h: &Hand, approach: &V3, closing: &V3) -> V3 {
    let mut c = *closing;
    if c.dot(&h.closing3) < 0.0 {
        c = -c;
    }
    let e = (grip_frame(&approach.normalize(), &c) * grip_frame(&h.approach, &h.closing3).inverse()).scaled_axis();
    // Two frames a rounding apart have a trace just over 3, whose angle's acos is NaN.
    if e.iter().all(|x| x.is_finite()) { e } else { V3::zeros() }
}

/// The frame of a hand whose fingers point along unit `approach` and close along `closing`
/// (made orthogonal to it): columns closing, approach × closing, approach.
pub(super) fn grip_frame(approach: &V3, closing: &V3) -> Rotation3<f64> {
    let c = (closing - approach * approach.dot(closing))
        .try_normalize(1e-9)
        .unwrap_or_else(|| approach.cross(&V3::x()).normalize());
    Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[c, approach.cross(&c), *approach]))
}

/// The angle about +z from horizontal direction `from` to `to`, in (-π, π].
pub(super) fn signed_angle(from: &V3, to: &V3) -> f64 {
    from.cross(to).z.atan2(from.dot(to))
}

/// The action that moves the hand towards `target` with the fingers pointing along `approach`
/// and closing along `closing`, at most `speed` action units of translation.
pub(super) fn steer_pose(h: &Hand, target: V3, approach: V3, closing: V3, speed: f64, grip: f64) -> [f64; 7] {
    let dp = (target - h.pos) / POS_SCALE * 2.0;
    let dp = if dp.norm() > speed { dp * (speed / dp.norm()) } else { dp };
    let rot = orientation_error(h, &approach, &closing) / ROT_SCALE * 1.5;
    let rot = if rot.norm() > 1.0 { rot / rot.norm() } else { rot };
    [dp.x, dp.y, dp.z, rot.x, rot.y, rot.z, grip]
}

/// [`steer_pose`] with the fingers pointing down and closing along horizontal `axis`.
pub(super) fn steer(h: &Hand, target: V3, axis: V3, speed: f64, grip: f64) -> [f64; 7] {
    steer_pose(h, target, -V3::z(), axis, speed, grip)
}

pub(super) fn reached_pose(h: &Hand, target: V3, approach: V3, closing: V3, tol: f64) -> bool {
    (target - h.pos).norm() < tol && orientation_error(h, &approach, &closing).norm() < 0.08
}

pub(super) fn reached(h: &Hand, target: V3, axis: V3, tol: f64) -> bool {
    reached_pose(h, target, -V3::z(), axis, tol)
}

/// Stay where the hand is, fingers as they are commanded (open).
pub(super) fn hold(h: &Hand) -> [f64; 7] {
    steer(h, h.pos, h.closing, 0.0, -1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_is_taken_modulo_a_half_turn_and_signed_angles_are_not() {
        let (x, y) = (V3::x(), V3::y());
        assert!((yaw_between(&x, &y) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(yaw_between(&x, &-x).abs() < 1e-12, "the gripper is symmetric");
        assert!((signed_angle(&x, &-y) + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((signed_angle(&x, &-x).abs() - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn steering_points_the_fingers_down_and_moves_towards_the_target() {
        // Fingers pointing along +x, closing along y: the rotation tips them down about +y.
        let h = Hand {
            pos: V3::zeros(),
            approach: V3::x(),
            closing: V3::y(),
            closing3: V3::y(),
            fingertips: [V3::zeros(); 2],
        };
        let a = steer(&h, V3::new(0.0, 0.0, -0.01), V3::y(), 1.0, 1.0);
        assert!(a[2] < 0.0 && a[0].abs() < 1e-12 && a[1].abs() < 1e-12);
        assert!(a[4] > 0.0 && a[3].abs() < 1e-9 && a[5].abs() < 1e-9, "{a:?}");
        assert_eq!(a[6], 1.0);
        let at_rest = Hand {
            pos: V3::zeros(),
            approach: -V3::z(),
            closing: V3::y(),
            closing3: V3::y(),
            fingertips: [V3::zeros(); 2],
        };
        assert!(reached(&at_rest, V3::zeros(), -V3::y(), 0.001), "either closing direction will do");
    }
}
