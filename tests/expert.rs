//! The scripted expert on real LIBERO tasks: it must solve them through the same OSC_POSE actions
//! any policy sends, on both robots, and its noise must be seeded.

mod common;

use libero_core::observe::world;
use libero_core::run::episode::{self, Protocol};
use libero_core::task::suite::Registry;
use libero_interface::Policy;
use libero_policies::Scripted;

fn solve(id: &str, embodiment: &str, temperature: f64, seed: u64) -> (bool, u32, Vec<[f64; 7]>) {
    let (env, started) = common::episode_for(id, embodiment, &[]);
    run_expert(id, env, started, temperature, seed)
}

fn run_expert(
    id: &str,
    mut env: libero_core::sim::Env,
    started: libero_core::run::Started,
    temperature: f64,
    seed: u64,
) -> (bool, u32, Vec<[f64; 7]>) {
    let task = Registry::builtin().task(id).unwrap();
    let mut policy = Scripted::new(temperature, 0);
    policy.reset(&started.info, seed).unwrap();
    let needs = policy.needs();
    assert!(needs.privileged && needs.cameras.is_empty());
    let protocol = Protocol { wait_steps: 10, replan: 5, max_steps: task.max_steps };
    let mut actions = Vec::new();
    let outcome = episode::run(
        &mut env,
        None,
        &mut policy,
        &needs,
        &started,
        &protocol,
        episode::on_step(|_, _, a| actions.push(*a)),
    );
    assert!(outcome.error.is_none(), "{id}: {:?}", outcome.error);
    (outcome.success, outcome.steps, actions)
}

#[test]
fn the_expert_solves_a_task_of_every_skill() {
    for id in [
        // Pick and place into a basket, onto a plate, two objects onto one burner.
        "libero_object/pick_up_the_alphabet_soup_and_place_it_in_the_basket",
        "libero_spatial/pick_up_the_black_bowl_next_to_the_plate_and_place_it_on_the_plate",
        "libero_10/KITCHEN_SCENE8_put_both_moka_pots_on_the_stove",
        // A drawer pulled open by its handle, a knob twisted.
        "libero_goal/open_the_middle_drawer_of_the_cabinet",
        "libero_goal/turn_on_the_stove",
    ] {
        let (success, steps, _) = solve(id, "panda", 0.0, 0);
        assert!(success, "{id}: not solved in {steps} steps");
    }
}

#[test]
fn the_same_expert_solves_tasks_on_the_ur5e_and_the_iiwa() {
    for embodiment in ["ur5e", "iiwa"] {
        for id in
            ["libero_goal/put_the_bowl_on_the_plate", "libero_object/pick_up_the_ketchup_and_place_it_in_the_basket"]
        {
            let (success, steps, _) = solve(id, embodiment, 0.0, 0);
            assert!(success, "{id} on the {embodiment}: not solved in {steps} steps");
        }
    }
}

#[test]
fn the_expert_puts_a_mug_into_the_microwave_and_closes_it() {
    let (success, steps, _) =
        solve("libero_10/KITCHEN_SCENE6_put_the_yellow_and_white_mug_in_the_microwave_and_close_it", "panda", 0.0, 0);
    assert!(success, "not solved in {steps} steps");
}

#[test]
fn the_expert_lifts_a_plate_by_its_rim_from_the_side_the_hand_can_reach() {
    // The plate's rim is slanted strips: the pinch lets it swing down as it leaves the table and
    // still holds it. Episode 3 of seed 0 stands the wooden cabinet beside the plate, so the
    // rim facing the robot is out of reach (the palm meets the cabinet's top on the way down).
    for episode in [0, 3] {
        solves_eval_episode("integral/task-plate-stove", episode);
    }
}

/// The expert solves episode `episode` of seed 0, started as `eval` starts it.
fn solves_eval_episode(id: &str, episode: usize) {
    let (env, started) = common::eval_episode(id, 0, episode, 10);
    let (success, steps, _) = run_expert(id, env, started, 0.0, 0);
    assert!(success, "{id} episode {episode}: not solved in {steps} steps");
}

#[test]
fn the_expert_puts_a_bottle_into_a_tray_whose_region_lies_on_its_side() {
    // The wooden tray's contain region is a site turned a quarter about y (its third axis along
    // the world's x); read as upright it was a 27 cm-tall cavity under a roof. Episode 0 of seed
    // 0 failed that way: the bottle, grasped by its far side for a sideways entry, fell over.
    solves_eval_episode("libero_90/LIVING_ROOM_SCENE3_pick_up_the_ketchup_and_put_it_in_the_tray", 0);
}

#[test]
fn the_expert_swings_the_microwave_door_open_by_its_handle_then_pushes_it() {
    // LIBERO's Open needs the door 75° round its hinge; the arm follows the handle a third of
    // the way, then pushes the door from inside.
    let (success, steps, _) = solve("libero_90/KITCHEN_SCENE7_open_the_microwave", "panda", 0.0, 0);
    assert!(success, "not solved in {steps} steps");
}

#[test]
fn the_expert_slides_a_frying_pan_onto_a_shelf_under_its_board() {
    // The shelf's region is on its side and its board 5 mm thick: the expert must see the roof
    // to come in sideways.
    solves_eval_episode("libero_90/KITCHEN_SCENE9_put_the_frying_pan_under_the_cabinet_shelf", 0);
}

#[test]
fn the_expert_leans_its_fingers_to_grasp_a_bottle_next_to_the_robots_base() {
    // The salad dressing stands 24 cm in front of the base: a hand pointing straight down gets
    // no nearer than 3 cm short of it with the elbow folded to its limit, and came down on the
    // bottle's cap and knocked it over.
    solves_eval_episode("libero_90/LIVING_ROOM_SCENE4_pick_up_the_salad_dressing_and_put_it_in_the_tray", 1);
}

#[test]
fn the_expert_carries_a_mug_over_the_caddy_it_puts_it_next_to() {
    // The mug, held by its handle, goes next to the caddy's 17 cm back; carried at the height
    // the table region alone asks for, the fingers ran into the caddy and the mug swung out of
    // them (every failing episode of the task, 5/20 before the carry cleared the way).
    solves_eval_episode(
        "libero_90/STUDY_SCENE1_pick_up_the_yellow_and_white_mug_and_place_it_to_the_right_of_the_caddy",
        0,
    );
}

#[test]
fn the_expert_holds_a_mug_no_deeper_than_its_fingers_are_long() {
    // The red mug's handle and wall were pinched 6.8 cm under its top, the palm came down on
    // the rim and tipped the mug over (seed 0 episode 0 failed; 15/20 on the task before).
    solves_eval_episode("libero_90/LIVING_ROOM_SCENE5_put_the_red_mug_on_the_left_plate", 0);
}

#[test]
fn temperature_noise_is_seeded_per_episode() {
    let id = "libero_goal/put_the_bowl_on_the_plate";
    let (_, _, a) = solve(id, "panda", 0.3, 7);
    let (_, _, b) = solve(id, "panda", 0.3, 7);
    let (_, _, c) = solve(id, "panda", 0.3, 8);
    assert_eq!(a, b, "same seed, same actions");
    assert_ne!(a, c, "another seed, other actions");
    let (_, _, clean) = solve(id, "panda", 0.0, 7);
    assert_ne!(a, clean, "noise changes the actions");
}

#[test]
fn the_world_snapshot_names_goal_objects_regions_and_keypoints() {
    let env = common::env_for("libero_goal/open_the_top_drawer_and_put_the_bowl_inside", "panda", &[]);
    let w = world::snapshot(&env);
    assert_eq!(w.goal.len(), 1);
    assert_eq!((w.goal[0].predicate.as_str(), w.goal[0].holds), ("in", false));
    let bowl = &w.objects["akita_black_bowl_1"];
    assert!(bowl.movable && !bowl.parts.is_empty());
    let cabinet = &w.objects["wooden_cabinet_1"];
    assert!(!cabinet.movable && cabinet.joints.iter().all(|j| j.slide));
    let drawer = &w.regions["wooden_cabinet_1_top_region"];
    assert_eq!(drawer.parent.as_deref(), Some("wooden_cabinet_1"));
    assert_eq!(drawer.joints, ["wooden_cabinet_1_top_level"]);
    assert_eq!(w.grip.pos, env.proprio().eef_pos);
    for k in ["palm", "left_fingertip", "right_fingertip"] {
        assert!(w.keypoints.contains_key(k), "keypoint {k}");
    }
}
