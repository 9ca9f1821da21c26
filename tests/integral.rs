//! LIBERO-INTEGRAL through the real binary: its 20 tasks listed with their categories and
//! instructions, its camera and robot-init variants as LIBERO-Plus computes them, and the
//! scripted expert solving its tasks.

mod common;

use common::{png_mad, run, stderr, tmp, trace_line0};
use serde_json::Value;

const INTEGRAL_INSTRUCTIONS: [&str; 10] = [
    "Pick the alphabet soup and place it in the basket",
    "Put both the cream cheese box and the butter in the basket",
    "Put both moka pots on the stove",
    "Put the yellow and white mug in the microwave and close it",
    "Pick the akita black bowl next to the ramekin and place it on the plate",
    "Put the plate on the stove",
    "Put the white mug on the left plate and put the yellow and white mug on the right plate",
    "Put the wine bottle on the top of the drawer",
    "Put both the cream cheese box and the butter in the basket",
    "Pick up the book and place it in the back compartment of the caddy",
];

#[test]
fn integral_lists_the_20_tasks() {
    let o = run(&["tasks", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let tasks: Vec<Value> = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(tasks.len(), 20);
    let cats: Vec<&str> = tasks.iter().map(|t| t["category"].as_str().unwrap()).collect();
    assert_eq!(
        cats[..10],
        ["Swap", "Swap", "Object", "Object", "Task", "Task", "Camera", "Camera", "RobotInit", "RobotInit"]
    );
    assert!(cats[10..].iter().all(|c| *c == "UR5"));
    for (t, want) in tasks.iter().zip(INTEGRAL_INSTRUCTIONS) {
        assert_eq!(t["language"], want, "{}", t["id"]);
        assert_eq!(t["embodiment"], "panda");
    }
    // The UR5 tasks keep their base BDDL's instruction.
    let ur5 = &tasks[19];
    assert_eq!(ur5["embodiment"], "ur5e");
    assert_eq!(ur5["language"], "Put the bowl on the plate");
    assert_eq!(ur5["bddl"], "bddl_files/libero_goal/put_the_bowl_on_the_plate.bddl");
    assert!(tasks.iter().all(|t| t["id"].as_str().unwrap().starts_with("integral/")));
}

#[test]
fn camera_variants_move_the_agentview_as_libero_plus_computes() {
    let base = "libero_10/LIVING_ROOM_SCENE5_put_the_white_mug_on_the_left_plate_and_put_the_yellow_and_white_mug_on_the_right_plate";
    let b = trace_line0(&["--task", base], "cam-base");
    // Pool entry 0 of this task is LIBERO-Plus's view_0_0_145_0_0: the distance to (0, 0, 0.8)
    // scaled by 1.45 from (0.6066, 0, 0.96).
    let v = trace_line0(&["--task", "integral/camera-two-mugs-plates", "--variant", "0"], "cam-var");
    let pos: Vec<f64> =
        v["cameras"]["agentview"]["pos"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let expected = [(0.6066 * 1.45f64 * 1e4).round() / 1e4, 0.0, ((0.8 + 0.16 * 1.45f64) * 1e4).round() / 1e4];
    for i in 0..3 {
        assert!((pos[i] - expected[i]).abs() < 2e-4, "{pos:?} vs {expected:?}");
    }
    assert_eq!(v["cameras"]["wrist"], b["cameras"]["wrist"], "only the agentview moves");
    assert_eq!(v["objects"], b["objects"], "the scene is the base task's");

    let out0 = tmp("cam-render-0");
    let out1 = tmp("cam-render-1");
    assert!(run(&["render", "--task", base, "--size", "64", "--out", out0.to_str().unwrap()]).status.success());
    assert!(
        run(&[
            "render",
            "--task",
            "integral/camera-two-mugs-plates",
            "--variant",
            "20",
            "--size",
            "64",
            "--out",
            out1.to_str().unwrap()
        ])
        .status
        .success()
    );
    assert!(
        png_mad(&out0.join("agentview.png"), &out1.join("agentview.png")) > 10.0,
        "the moved agentview renders a different image"
    );
    assert!(png_mad(&out0.join("wrist.png"), &out1.join("wrist.png")) < 0.5, "the wrist view does not change");
}

#[test]
fn robot_init_variants_start_the_arm_at_the_perturbed_joints() {
    let base = "libero_10/STUDY_SCENE1_pick_up_the_book_and_place_it_in_the_back_compartment_of_the_caddy";
    let b = trace_line0(&["--task", base], "ri-base");
    let v = trace_line0(&["--task", "integral/robotinit-book-caddy", "--variant", "0"], "ri-var");
    let q: Vec<f64> = v["joint_pos"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let home = [0.0, -0.161037389, 0.0, -2.44459747, 0.0, 2.2267522, std::f64::consts::FRAC_PI_4];
    let dist = q.iter().zip(home).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
    // Pool entry 0 is LIBERO-Plus's initstate_296: band 201–300, so 0.3 rad from the default pose.
    assert!((dist - 0.3).abs() < 1e-6, "L2 distance {dist}");
    assert_eq!(v["objects"], b["objects"], "objects stay at the base init state");
}

#[test]
fn the_scripted_expert_solves_the_integral_tasks() {
    let dir = tmp("integral-eval");
    let o = run(&["eval", "--policy", "scripted", "--episodes", "1", "--seeds", "0", "--out", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<Value> = std::fs::read_to_string(dir.join("episodes.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 20);
    for l in &lines {
        assert!(l["error"].is_null(), "{l}");
        assert!(l["steps"].as_u64().unwrap() > 0, "{l}");
    }
    // Every task is solved on episode 0 but the cream cheese one under a perturbed arm, where a
    // milk carton stops the hand short of its grasp (see the expert's results in the docs).
    let failed: Vec<&str> =
        lines.iter().filter(|l| l["success"] != true).map(|l| l["task"].as_str().unwrap()).collect();
    assert!(
        failed.iter().all(|t| *t == "integral/robotinit-cream-cheese-butter-basket"),
        "the expert failed {failed:?}"
    );
    let s: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let cats = s["categories"].as_object().unwrap();
    assert_eq!(cats.keys().collect::<Vec<_>>(), ["Camera", "Object", "RobotInit", "Swap", "Task", "UR5"]);
    let ur5: Vec<&Value> = s["tasks"].as_array().unwrap().iter().filter(|t| t["category"] == "UR5").collect();
    assert!(ur5.len() == 10 && ur5.iter().all(|t| t["embodiment"] == "ur5e"));
}
