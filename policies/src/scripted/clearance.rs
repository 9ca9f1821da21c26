//! Whether the hand can reach a grasp: its collision boxes (the World's `hand`), carried to the
//! grasp pose and swept down to it from where the straight descent starts, tested against every
//! other object's boxes with parry.

use libero_interface::{World, WorldObject};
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
        let poses: Vec<Isometry3<f64>> =
            (0..=steps).map(|k| grip_pose(g.pos + V3::z() * (0.01 * k as f64), &-V3::z(), &g.axis)).collect();
        let swept = |(shape, rel): &(Cuboid, Isometry3<f64>)| {
            shape.aabb(&(poses[0] * rel)).merged(&shape.aabb(&(poses[steps] * rel)))
        };
        let Some(reach) = self.hand.iter().map(swept).reduce(|a, b| a.merged(&b)) else { return true };
        let near: Vec<_> =
            self.obstacles.iter().filter(|(_, _, aabb)| aabb.maxs.z > g.pos.z && aabb.intersects(&reach)).collect();
        !poses.iter().any(|at| {
            self.hand.iter().any(|(shape, rel)| {
                let pose = at * rel;
                near.iter()
                    .any(|(other, other_pose, _)| intersection_test(&pose, shape, other_pose, other).unwrap_or(false))
            })
        })
    }

    /// The lowest grip height, from `z` up, at which the hand at grasp `g` and the object it
    /// holds (`held`, as it stands now), carried level along the straight line from the grasp
    /// to `to`, pass every other object with [`CARRY_MARGIN`] to spare (2 cm steps along the
    /// way, 1 cm steps up); at most [`MAX_CARRY_RAISE`] above `z`. The carry height from the target's top alone let a hand
    /// holding a mug by its handle sweep through the tall back of the caddy the mug goes next to.
    pub(super) fn carry_height(&self, held: &WorldObject, g: &Grasp, to: V3, z: f64) -> f64 {
        let at = |p: V3| grip_pose(p, &-V3::z(), &g.axis);
        let moving: Vec<(Cuboid, Isometry3<f64>)> = self
            .hand
            .iter()
            .copied()
            .chain(held.parts.iter().map(cuboid).map(|(shape, pose)| (shape, at(g.pos).inverse() * pose)))
            .collect();
        let hits = |p: V3| {
            moving.iter().any(|(shape, rel)| {
                let pose = at(p) * rel;
                let aabb = shape.aabb(&pose);
                self.obstacles.iter().any(|(other, other_pose, other_aabb)| {
                    aabb.intersects(other_aabb) && intersection_test(&pose, shape, other_pose, other).unwrap_or(false)
                })
            })
        };
        let steps = ((to.xy() - g.pos.xy()).norm() / 0.02).ceil().max(1.0) as usize;
        let mut height = z;
        for k in 0..=steps {
            let p = g.pos + (to - g.pos) * (k as f64 / steps as f64);
            while height < z + MAX_CARRY_RAISE && hits(V3::new(p.x, p.y, height - CARRY_MARGIN)) {
                height += 0.01;
            }
        }
        height.min(z + MAX_CARRY_RAISE)
    }
}

/// How far above everything the carried object and the hand pass.
const CARRY_MARGIN: f64 = 0.015;
/// The most the carry is raised above its target-derived height to clear what lies between.
const MAX_CARRY_RAISE: f64 = 0.15;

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
        let world = World {
            goal: vec![],
            objects,
            regions: BTreeMap::new(),
            grip: Frame { pos: [0.0; 3], mat: IDENTITY },
            keypoints: BTreeMap::new(),
            hand: vec![palm],
            base: [0.0; 3],
        };
        let h = Hand {
            pos: V3::zeros(),
            approach: -V3::z(),
            closing: V3::x(),
            closing3: V3::x(),
            fingertips: [V3::zeros(); 2],
        };
        let c = Clearance::new(&world, &h, "plate");
        let at = V3::new(0.3, 0.0, 0.005);
        assert!(!c.clear(&Grasp { pos: at, axis: V3::x() }), "the palm's end comes down on the cabinet");
        assert!(c.clear(&Grasp { pos: at, axis: V3::y() }), "turned a quarter, it clears it");
        assert!(c.clear(&Grasp { pos: V3::new(0.3, 0.0, 0.25), axis: V3::x() }), "above it, nothing in the way");
    }

    #[test]
    fn the_carry_is_raised_over_what_stands_on_the_way_and_no_higher() {
        // A palm 20 cm long along the closing axis (y), 5.5–14.5 cm above the grip site, over
        // a 10 cm tall mug whose top is at the grip site, carried from x = 0 to x = 0.6 at a
        // grip height of 0.2.
        let palm = part([0.0, 0.0, 0.3], [0.03, 0.1, 0.045]);
        let mug = object(vec![part([0.0, 0.0, 0.15], [0.04, 0.04, 0.05])]);
        let carried = |tall: f64| {
            let objects = BTreeMap::from([
                ("mug".to_string(), mug.clone()),
                ("table".to_string(), object(vec![part([0.3, 0.0, -0.05], [1.0, 1.0, 0.05])])),
                // Beside the way, 6–10 cm off its line: the palm's end passes over it, the mug not.
                ("caddy".to_string(), object(vec![part([0.3, 0.08, tall / 2.0], [0.05, 0.02, tall / 2.0])])),
            ]);
            let world = World {
                goal: vec![],
                objects,
                regions: BTreeMap::new(),
                grip: Frame { pos: [0.0; 3], mat: IDENTITY },
                keypoints: BTreeMap::new(),
                hand: vec![palm.clone()],
                base: [0.0; 3],
            };
            let h = Hand {
                pos: V3::new(0.0, 0.0, 0.2),
                approach: -V3::z(),
                closing: V3::y(),
                closing3: V3::y(),
                fingertips: [V3::zeros(); 2],
            };
            let g = Grasp { pos: V3::new(0.0, 0.0, 0.2), axis: V3::y() };
            Clearance::new(&world, &h, "mug").carry_height(&mug, &g, V3::new(0.6, 0.0, 0.2), 0.2)
        };
        // The palm's lowest face is 5.5 cm above the grip: a 30 cm caddy needs the grip at
        // 0.30 - 0.055 + 0.015 (the margin) = 0.26, in centimetre steps.
        let raised = carried(0.3);
        assert!(raised > 0.255 && raised < 0.275, "{raised}");
        // A 20 cm one is already below the palm and beside the mug.
        assert_eq!(carried(0.2), 0.2);
        // One too tall to clear is passed at most 15 cm higher.
        assert!((carried(1.0) - 0.35).abs() < 1e-9);
    }
}
