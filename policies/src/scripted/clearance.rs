//! Whether the hand can reach a grasp: its collision boxes (the World's `hand`), carried to the
//! grasp pose and swept down to it from where the straight descent starts, tested against every
//! other object's boxes with parry.

use libero_interface::World;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::query::intersection_test;
use parry3d_f64::shape::Cuboid;

use super::geometry::{Grasp, V3, cuboid};
use super::hand::{Hand, grip_frame};

/// How far above a grasp the hand starts its straight descent (the Approach's `above`).
pub(super) const DESCENT: f64 = 0.08;

pub(super) struct Clearance {
    /// The hand's boxes in its grip frame (origin at the grip site).
    hand: Vec<(Cuboid, Isometry3<f64>)>,
    /// Every other object's boxes, world frame.
    obstacles: Vec<(Cuboid, Isometry3<f64>, Aabb)>,
}

fn grip_pose(pos: V3, approach: &V3, closing: &V3) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(pos), UnitQuaternion::from_rotation_matrix(&grip_frame(approach, closing)))
}

impl Clearance {
    /// The hand as it is now, against everything but `object`, the one it goes to grasp.
    pub(super) fn new(world: &World, h: &Hand, object: &str) -> Self {
        let here = grip_pose(h.pos, &h.approach, &h.closing3).inverse();
        let hand = world.hand.iter().map(cuboid).map(|(shape, pose)| (shape, here * pose)).collect();
        let obstacles = world
            .objects
            .iter()
            .filter(|(name, _)| name.as_str() != object)
            .flat_map(|(_, o)| o.parts.iter().map(cuboid))
            .map(|(shape, pose)| {
                let aabb = shape.aabb(&pose);
                (shape, pose, aabb)
            })
            .collect();
        Clearance { hand, obstacles }
    }

    /// Whether the hand, fingers down and closing along the grasp's axis, meets nothing from
    /// [`DESCENT`] above the grasp down to it, in 1 cm steps. What lies wholly below the grip
    /// site (the table a plate stands on) is the fingertips' to touch, not an obstacle.
    pub(super) fn clear(&self, g: &Grasp) -> bool {
        let steps = (DESCENT / 0.01).round() as usize;
        let poses: Vec<Isometry3<f64>> = (0..=steps).map(|k| grip_pose(g.pos + V3::z() * (0.01 * k as f64), &-V3::z(), &g.axis)).collect();
        let swept = |(shape, rel): &(Cuboid, Isometry3<f64>)| shape.aabb(&(poses[0] * rel)).merged(&shape.aabb(&(poses[steps] * rel)));
        let Some(reach) = self.hand.iter().map(swept).reduce(|a, b| a.merged(&b)) else { return true };
        let near: Vec<_> = self.obstacles.iter().filter(|(_, _, aabb)| aabb.maxs.z > g.pos.z && aabb.intersects(&reach)).collect();
        !poses.iter().any(|at| {
            self.hand.iter().any(|(shape, rel)| {
                let pose = at * rel;
                near.iter().any(|(other, other_pose, _)| intersection_test(&pose, shape, other_pose, other).unwrap_or(false))
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use libero_interface::Frame;

    use super::super::geometry::tests::{IDENTITY, object, part};
    use super::*;

    #[test]
    fn a_grasp_is_clear_unless_the_swept_hand_meets_another_object() {
        // A palm 20 cm long along the closing axis, 5.5–14.5 cm above the grip site; the hand
        // at the origin, fingers down, closing along x.
        let palm = part([0.0, 0.0, 0.1], [0.1, 0.03, 0.045]);
        let objects = BTreeMap::from([
            // Beside the grasp at (0.3, 0), 10 cm tall: in the way of a palm along x only.
            ("cabinet".to_string(), object(vec![part([0.42, 0.0, 0.05], [0.04, 0.1, 0.05])])),
            // Under everything, and the object grasped itself: never in the way.
            ("table".to_string(), object(vec![part([0.3, 0.0, -0.05], [0.5, 0.5, 0.05])])),
            ("plate".to_string(), object(vec![part([0.3, 0.0, 0.01], [0.2, 0.2, 0.01])])),
        ]);
        let world = World { goal: vec![], objects, regions: BTreeMap::new(), grip: Frame { pos: [0.0; 3], mat: IDENTITY }, keypoints: BTreeMap::new(), hand: vec![palm], base: [0.0; 3] };
        let h = Hand { pos: V3::zeros(), approach: -V3::z(), closing: V3::x(), closing3: V3::x(), fingertips: [V3::zeros(); 2] };
        let c = Clearance::new(&world, &h, "plate");
        let at = V3::new(0.3, 0.0, 0.005);
        assert!(!c.clear(&Grasp { pos: at, axis: V3::x() }), "the palm's end comes down on the cabinet");
        assert!(c.clear(&Grasp { pos: at, axis: V3::y() }), "turned a quarter, it clears it");
        assert!(c.clear(&Grasp { pos: V3::new(0.3, 0.0, 0.25), axis: V3::x() }), "above it, nothing in the way");
    }
}
