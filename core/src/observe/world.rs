//! The privileged [`World`] snapshot a scripted expert plans from: goal, object poses, collision
//! boxes, joints and region sites, read from the simulator without changing it.

use std::collections::BTreeMap;

use libero_interface::{Frame, GoalAtom, Part, World, WorldJoint, WorldObject, WorldRegion};
use mujoco_rs::prelude::*;

use crate::sim::env::Env;
use crate::sim::predicates;

fn frame(pos: [f64; 3], mat: [f64; 9]) -> Frame {
    Frame { pos, mat }
}

/// Reads the current state of `env` as a [`World`].
pub fn snapshot(env: &Env) -> World {
    let (cs, model, data) = (&env.compiled, env.model(), env.data());
    let (xpos, xmat) = (data.xpos(), data.xmat());
    let body_frame = |b: usize| frame(xpos[b], xmat[b]);
    let body_name = |b: usize| model.id_to_name(MjtObj::mjOBJ_BODY, b as i32).unwrap_or_default().to_string();
    let state = predicates::State { cs, data };
    let goal = cs
        .scene
        .problem
        .goal
        .iter()
        .map(|a| GoalAtom { predicate: a.predicate.clone(), args: a.args.clone(), holds: state.holds(a) })
        .collect();

    // A collision geom as its bounding box in the geom's own frame (`geom_aabb`).
    let part = |g: usize| {
        let aabb = model.geom_aabb()[g];
        Part {
            body: body_name(model.geom_bodyid()[g] as usize),
            frame: frame(data.geom_xpos()[g], data.geom_xmat()[g]),
            center: [aabb[0], aabb[1], aabb[2]],
            half: [aabb[3], aabb[4], aabb[5]],
        }
    };
    let mut objects = BTreeMap::new();
    for (k, (obj, index)) in cs.scene.objects.iter().zip(&cs.index.objects).enumerate() {
        let parts = (0..cs.index.geom_owner.len()).filter(|&g| cs.index.geom_owner[g] == Some(k)).map(part).collect();
        let joints = obj
            .joints
            .iter()
            .filter_map(|n| {
                let j = model.name_to_id(MjtObj::mjOBJ_JOINT, n);
                let j = usize::try_from(j).ok()?;
                let kind = model.jnt_type()[j];
                (kind == MjtJoint::mjJNT_HINGE || kind == MjtJoint::mjJNT_SLIDE).then(|| WorldJoint {
                    name: n.clone(),
                    slide: kind == MjtJoint::mjJNT_SLIDE,
                    qpos: data.qpos()[model.jnt_qposadr()[j] as usize],
                    range: model.jnt_range()[j],
                    anchor: data.xanchor()[j],
                    axis: data.xaxis()[j],
                    body: body_name(model.jnt_bodyid()[j] as usize),
                })
            })
            .collect();
        objects.insert(
            obj.name.clone(),
            WorldObject {
                category: obj.category.clone(),
                movable: index.free.is_some(),
                frame: body_frame(index.body),
                bottom_offset: obj.bottom_offset,
                top_offset: obj.top_offset,
                horizontal_radius: obj.horizontal_radius,
                parts,
                joints,
            },
        );
    }

    let regions = cs
        .scene
        .regions
        .iter()
        .zip(&cs.index.regions)
        .map(|(r, index)| {
            let site = frame(data.site_xpos()[index.site], data.site_xmat()[index.site]);
            (
                r.name.clone(),
                WorldRegion { frame: site, size: r.size, parent: r.parent.clone(), joints: r.joints.clone() },
            )
        })
        .collect();
    let grip = cs.index.grip_site;
    let keypoints = cs
        .index
        .keypoints
        .iter()
        .zip(&cs.scene.embodiment.keypoints)
        .map(|((body, offset), k)| {
            (k.name.clone(), crate::observe::tracks::body_point(env, *body, &(*offset).into()).into())
        })
        .collect();
    let hand = cs.index.hand_geoms.iter().copied().map(part).collect();
    let base = body_frame(cs.index.base_body).pos;
    World { goal, objects, regions, grip: frame(data.site_xpos()[grip], data.site_xmat()[grip]), keypoints, hand, base }
}

#[cfg(test)]
mod tests {
    use crate::sim::fixture;

    #[test]
    fn the_snapshot_reads_goal_objects_regions_and_the_grip_site() {
        // The bowl beside the plate, the drawer open.
        let mut env = fixture::env(0.2);
        env.set_joint("cabinet_1_drawer_joint", -0.16).unwrap();
        let w = super::snapshot(&env);
        assert_eq!(
            w.goal.iter().map(|a| (a.predicate.as_str(), a.holds)).collect::<Vec<_>>(),
            [("on", false), ("open", true)]
        );
        assert_eq!(w.objects.keys().collect::<Vec<_>>(), ["bowl_1", "cabinet_1", "plate_1"]);
        let (bowl, cabinet) = (&w.objects["bowl_1"], &w.objects["cabinet_1"]);
        assert!(bowl.movable && !cabinet.movable);
        assert_eq!(bowl.frame.pos, env.object_pose("bowl_1").unwrap().0);
        assert_eq!(bowl.parts.len(), 1);
        assert_eq!((cabinet.joints.len(), cabinet.joints[0].slide, cabinet.joints[0].qpos), (1, true, -0.16));
        assert_eq!(w.regions["cabinet_1_drawer_region"].parent.as_deref(), Some("cabinet_1"));
        let (pos, mat) = env.grip_pose();
        assert_eq!((w.grip.pos, w.grip.mat), (pos, mat));
        assert_eq!(w.keypoints.keys().collect::<Vec<_>>(), ["flange", "tcp"]);
        assert_eq!(w.base, [0.0, 0.0, 0.8], "the fixture's robot0_base");
        assert!(
            !w.hand.is_empty()
                && w.hand.iter().all(|p| p.body.starts_with("robot0_") || p.body.starts_with("gripper0_")),
            "{:?}",
            w.hand
        );
    }
}
