//! Other robots in LIBERO scenes: placement, init-state transfer and the shared OSC_POSE
//! controller, for the UR5e and the IIWA (added by a spec file alone).

mod common;

use libero_core::sim::env::DUMMY_ACTION;

const TASKS: [&str; 3] = [
    "libero_goal/put_the_bowl_on_the_plate",
    "libero_10/LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket",
    "libero_object/pick_up_the_orange_juice_and_place_it_in_the_basket",
];

#[test]
fn home_grip_site_is_the_pandas_in_every_arena_family() {
    for id in TASKS {
        for other in ["ur5e", "iiwa"] {
            let (mut panda, mut robot) = (common::env_for(id, "panda", &[]), common::env_for(id, other, &[]));
            for env in [&mut panda, &mut robot] {
                let home = env.scene().embodiment.arm.home_qpos.clone();
                env.set_arm_joints(&home);
            }
            let ((pp, pm), (up, um)) = (panda.grip_pose(), robot.grip_pose());
            let d = (0..3).map(|i| (pp[i] - up[i]).powi(2)).sum::<f64>().sqrt();
            assert!(d < 1e-4, "{id}: {other} grip site {up:?} vs Panda {pp:?}");
            assert!((0..9).all(|i| (pm[i] - um[i]).abs() < 1e-4), "{id}: {other} orientation differs");
        }
    }
}

#[test]
fn objects_of_the_stored_state_carry_over_by_joint_name() {
    for id in TASKS {
        let (panda, ur5e) = (common::env_for(id, "panda", &[]), common::env_for(id, "ur5e", &[]));
        assert_eq!(ur5e.proprio().joint_pos.len(), 6);
        for o in panda.scene().objects.iter().filter(|o| !o.is_fixture) {
            assert_eq!(panda.object_pose(&o.name).unwrap(), ur5e.object_pose(&o.name).unwrap(), "{id}: {}", o.name);
        }
        assert_eq!(ur5e.proprio().joint_pos, ur5e.scene().embodiment.arm.home_qpos, "the arm starts at its home pose");
    }
}

#[test]
fn the_same_action_moves_every_robot_the_same_way() {
    let id = TASKS[0];
    let mut moved = Vec::new();
    for embodiment in ["panda", "ur5e", "iiwa"] {
        let mut env = common::env_for(id, embodiment, &[]);
        for _ in 0..10 {
            env.step(&DUMMY_ACTION, |_| {}).unwrap();
        }
        let start = env.grip_pose().0;
        for _ in 0..10 {
            env.step(&[0.0, 1.0, -0.5, 0.0, 0.0, 0.0, 1.0], |_| {}).unwrap();
        }
        let end = env.grip_pose().0;
        moved.push([end[0] - start[0], end[1] - start[1], end[2] - start[2]]);
    }
    let p = moved[0];
    for (name, u) in ["UR5e", "IIWA"].iter().zip(&moved[1..]) {
        assert!(u[1] > 0.05 && u[2] < -0.02, "{name} moved {u:?}");
        let diff = (0..3).map(|i| (p[i] - u[i]).powi(2)).sum::<f64>().sqrt();
        assert!(diff < 0.3 * (p[1].powi(2) + p[2].powi(2)).sqrt(), "Panda moved {p:?}, {name} {u:?}");
    }
}

#[test]
fn ur5e_reaches_above_every_object_and_region_of_the_ur5_tasks() {
    let registry = libero_core::task::suite::Registry::builtin();
    let tasks: Vec<_> =
        registry.tasks("integral").unwrap().into_iter().filter(|t| t.category.as_deref() == Some("UR5")).collect();
    assert_eq!(tasks.len(), 10);
    let mut unreachable = Vec::new();
    for task in tasks {
        let mut env = common::env_for(&task.id, "ur5e", &[]);
        let home = env.scene().embodiment.arm.home_qpos.clone();
        env.set_arm_joints(&home);
        let (_, down) = env.grip_pose();
        let mut targets: Vec<(String, [f64; 3])> = env
            .scene()
            .objects
            .iter()
            .filter(|o| !o.is_fixture)
            .map(|o| (o.name.clone(), env.object_pose(&o.name).unwrap().0))
            .collect();
        for (r, ix) in env.scene().regions.iter().zip(&env.compiled.index.regions) {
            targets.push((r.name.clone(), env.data().site_xpos()[ix.site]));
        }
        for (name, p) in targets {
            // 8 cm above the target, gripper pointing down as at home.
            let s = libero_core::calibrate::solve_arm_ik(&mut env, [p[0], p[1], p[2] + 0.08], down, &home);
            let (q, e_pos, e_ori) = (s.joints, s.position_error, s.orientation_error);
            let ranges = env.model().jnt_range();
            let within = env.scene().robot.arm_joints.iter().zip(&q).all(|(j, v)| {
                let id = env.model().name_to_id(mujoco_rs::prelude::MjtObj::mjOBJ_JOINT, j) as usize;
                (ranges[id][0]..=ranges[id][1]).contains(v)
            });
            if e_pos > 0.005 || e_ori > 0.02 || !within {
                unreachable
                    .push(format!("{}: {name} (error {e_pos:.3} m, {e_ori:.3} rad, within limits {within})", task.id));
            }
        }
    }
    assert!(unreachable.is_empty(), "the UR5e cannot reach:\n{}", unreachable.join("\n"));
}
