//! Certified fidelity through the real binary on a sample (the full tables are documented
//! commands, `docs/src/parity.md`): `check --premises` settles init states and names a broken
//! `:init` fact, `check --audit` tells a variant that changes what it claims from one whose
//! prompt differs from its base's.

mod common;

use common::{run, stderr};
use serde_json::Value;

fn rows(o: &std::process::Output) -> Vec<Value> {
    String::from_utf8_lossy(&o.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn premises_hold_after_settling_and_a_broken_one_is_named() {
    let held = run(&[
        "check",
        "--premises",
        "--tasks",
        "libero_spatial/pick_up_the_black_bowl_on_the_ramekin_and_place_it_on_the_plate",
        "--inits",
        "3",
        "--json",
    ]);
    assert!(held.status.success(), "{}", stderr(&held));
    let r = &rows(&held)[0];
    assert_eq!((r["ok"].as_bool(), r["inits"].as_u64()), (Some(true), Some(3)), "{r}");
    assert!(r["facts"].as_u64().unwrap() >= 5, "{r}");
    // KITCHEN_SCENE7 says the white bowl starts on the microwave's top, whose site LIBERO puts
    // 1.3 cm above where the bowl rests: a finding on every init state.
    let broken =
        run(&["check", "--premises", "--tasks", "libero_90/KITCHEN_SCENE7_open_the_microwave", "--inits", "1"]);
    assert_eq!(broken.status.code(), Some(1), "{}", stderr(&broken));
    let out = String::from_utf8_lossy(&broken.stdout);
    assert!(out.contains("FAIL") && out.contains("init 0 (on white_bowl_1 microwave_1_top_side)"), "{out}");
}

#[test]
fn the_audit_passes_a_camera_variant_and_names_a_prompt_that_differs() {
    let tasks = [
        "plus/libero_goal/put_the_bowl_on_the_plate_view_335_15_100_0_0_initstate_0",
        "plus/libero_object/pick_up_the_milk_and_place_it_in_the_basket_language_5_view_0_0_100_0_0_initstate_0",
        "integral/camera-two-mugs-plates",
    ];
    let o = run(&["check", "--audit", "--tasks", &tasks.join(","), "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let r = rows(&o);
    assert_eq!(r.len(), 3);
    assert!(r[0]["ok"].as_bool().unwrap() && r[0]["image_db"].as_f64().unwrap() < 35.0, "{}", r[0]);
    assert_eq!(r[0]["base"], "libero_goal/put_the_bowl_on_the_plate");
    assert!(r[1]["ok"].as_bool().unwrap() && r[1]["prompt"].is_string(), "{}", r[1]);
    // LIBERO-INTEGRAL's table capitalises its instructions: the camera variant's prompt is not
    // its base's, and the audit says so.
    assert!(!r[2]["ok"].as_bool().unwrap(), "{}", r[2]);
    assert!(r[2]["problems"][0].as_str().unwrap().starts_with("leak: its BDDL prompt differs"), "{}", r[2]);
    assert_eq!(r[2]["case_only"], true, "{}", r[2]);
}
