//! LIBERO-PRO 2.0 (`--suite pro2`) on the real binary: without a checkout, LIBERO's 40 base tasks
//! × its live case families, filtered by kind, case id and mechanism, a release-only case refused
//! in one line naming `LIBERO_PRO2_ROOT`, base tasks built; with a miniature checkout the tests
//! write (a manifest in the release's format and its BDDLs), its instances, built from its files.

mod common;

use common::server::Server;
use common::{bin, data_root, stderr, tmp};
use sha2::Digest;

fn tasks(suite: &str, root: Option<&std::path::Path>) -> Vec<serde_json::Value> {
    let mut c = bin();
    c.args(["tasks", "--suite", suite, "--json"]);
    match root {
        Some(r) => c.env("LIBERO_PRO2_ROOT", r),
        None => c.env_remove("LIBERO_PRO2_ROOT"),
    };
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn without_a_checkout_the_suite_is_the_base_tasks_times_the_case_families() {
    let all = tasks("pro2", None);
    assert_eq!(all.len(), 40 * 43);
    for t in &all {
        let id = t["id"].as_str().unwrap();
        let parts: Vec<&str> = id.split('/').collect();
        assert_eq!((parts.len(), parts[0], parts[1]), (4, "pro2", t["base_suite"].as_str().unwrap()), "{id}");
        assert_eq!(parts[2], t["case_id"], "{id}");
        assert_eq!(t["instance"], "ours");
        assert_eq!(t["max_steps"], 300);
        // Those needing asset replacements, instances of other objects, changed geometry or textures are not built.
        let unbuilt = ["S06", "S11", "S22"];
        let runs = !unbuilt.contains(&parts[2]);
        assert_eq!(t["available"], runs, "{id}: LIBERO's own tasks and the cases the runtime has");
        assert_eq!(t["trigger"].is_string(), t["case_kind"] == "dynamic", "{id}");
    }
    for (filter, n) in [("pro2:dynamic", 20 * 40), ("pro2:static", 22 * 40), ("pro2:S12", 40), ("pro2:timing", 7 * 40)]
    {
        assert_eq!(tasks(filter, None).len(), n, "{filter}");
    }
    assert_eq!(tasks("pro2:d17,libero_goal", None).len(), 10);

    let o = bin()
        .env_remove("LIBERO_PRO2_ROOT")
        .args(["render", "--task", "pro2/libero_goal/D19/put_the_bowl_on_the_plate", "--out"])
        .arg(tmp("pro2-d19"))
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.trim_end().lines().count() == 1 && err.contains("LIBERO_PRO2_ROOT"), "{err}");

    let o =
        bin().env_remove("LIBERO_PRO2_ROOT").args(["check", "--suite", "pro2:base", "--sample", "2"]).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_checkout_s_manifest_instances_are_listed_and_built_from_its_files() {
    let root = tmp("pro2-checkout");
    let folder = "bddl/libero-pro2.0-1680-v1/libero_goal";
    std::fs::create_dir_all(root.join("assets").join(folder)).unwrap();
    // The release's base instance: LIBERO's BDDL with its perturbation spec appended.
    let libero =
        std::fs::read_to_string(data_root().join("bddl_files/libero_goal/put_the_bowl_on_the_plate.bddl")).unwrap();
    let at = libero.trim_end().rfind(')').unwrap();
    // Each instance carries the whole catalogue with one case active, as the release's do.
    let catalogue = "(:perturbations\n      (S13 (:operator asset_or_appearance) (:targets akita_black_bowl_1 plate_1) (:variant color_texture_reflection_or_surface_state) (:params (:interaction_mode placement)))\n      (D17 (:operator state_or_language_event) (:targets akita_black_bowl_1 gripper) (:trigger grasp_attempt) (:variant grasp_failure_result) (:params (:interaction_mode placement)))\n      (S06 (:operator asset_or_appearance) (:targets akita_black_bowl_1) (:variant same_class_or_unseen_instance) (:params (:asset_id test/cup) (:asset_scale 0.5)))\n      (S11 (:operator asset_or_appearance) (:targets akita_black_bowl_1) (:references cream_cheese_1) (:variant same_class_or_visually_similar_distractor) (:params (:asset_id test/cup) (:asset_scale 0.5))))";
    // Its asset catalogue with one model in a LIBERO object's layout, for S06 and S11.
    let assets = root.join("simulator-source/libero/libero/assets/perturbation_assets");
    std::fs::create_dir_all(assets.join("test")).unwrap();
    std::fs::write(
        assets.join("asset_catalog.json"),
        r#"{"format_version": 1, "assets": [{"id": "test/cup", "path": "test/cup.xml"}]}"#,
    )
    .unwrap();
    std::fs::write(
        assets.join("test/cup.xml"),
        r#"<mujoco model="cup"><worldbody><body><body name="object">
          <geom name="col" type="cylinder" size="0.04 0.05" pos="0 0 0.05" group="0" mass="0.1"/>
          <geom name="vis" type="cylinder" size="0.04 0.05" pos="0 0 0.05" group="1" contype="0" conaffinity="0" rgba="0.2 0.5 0.9 1"/>
        </body><site name="bottom_site" pos="0 0 0" size="0.005"/><site name="top_site" pos="0 0 0.1" size="0.005"/>
        <site name="horizontal_radius_site" pos="0.04 0 0" size="0.005"/></body></worldbody></mujoco>"#,
    )
    .unwrap();
    let instance = |case: &str, kind: &str| {
        format!(
            "{}\n  (:perturbation_config\n    (:schema_version 4)\n    (:source_suite libero_goal)\n    (:active_cases {case})\n    (:case_id {case})\n    (:case_kind {kind})\n    {catalogue}\n  )\n)\n",
            &libero[..at]
        )
    };
    let (bddl, s13, d17) = (instance("BASE", "base"), instance("S13", "static"), instance("D17", "dynamic"));
    let (s06, s11) = (instance("S06", "static"), instance("S11", "static"));
    let mut entries = Vec::new();
    for (case, kind, body, of) in [
        ("BASE", "base", bddl.as_str(), bddl.as_str()),
        ("D17", "dynamic", d17.as_str(), d17.as_str()),
        ("S01", "static", "edited", bddl.as_str()),
        ("S13", "static", s13.as_str(), s13.as_str()),
        ("S06", "static", s06.as_str(), s06.as_str()),
        ("S11", "static", s11.as_str(), s11.as_str()),
    ] {
        let path = format!("{folder}/{case}__put_the_bowl_on_the_plate.bddl");
        std::fs::write(root.join("assets").join(&path), body).unwrap();
        let sha = format!("{:x}", sha2::Sha256::digest(of.as_bytes()));
        entries.push(serde_json::json!({"suite": "libero_goal", "base_task_id": 8, "case_id": case, "case_kind": kind,
            "bddl_path": path, "bddl_sha256": sha, "task_version": "libero-pro2.0-1680-v1", "max_steps": 300,
            "reset_stabilization_steps": 10, "observation_schema_version": "libero_standard_v1",
            "action_schema_version": "libero_action_v1"}));
    }
    let manifest = serde_json::json!({"manifest_version": "libero-pro2.0-1680-v1", "task_count": 6, "tasks": entries});
    std::fs::write(root.join("assets/task_manifest.json"), manifest.to_string()).unwrap();

    let listed = tasks("pro2", Some(&root));
    let ids: Vec<&str> = listed.iter().map(|t| t["id"].as_str().unwrap()).collect();
    assert_eq!(
        ids,
        [
            "pro2/libero_goal/BASE/put_the_bowl_on_the_plate",
            "pro2/libero_goal/D17/put_the_bowl_on_the_plate",
            "pro2/libero_goal/S01/put_the_bowl_on_the_plate",
            "pro2/libero_goal/S13/put_the_bowl_on_the_plate",
            "pro2/libero_goal/S06/put_the_bowl_on_the_plate",
            "pro2/libero_goal/S11/put_the_bowl_on_the_plate"
        ]
    );
    assert!(listed.iter().all(|t| t["instance"] == "release"));
    assert!([0, 1, 3, 4, 5].iter().all(|&i| listed[i]["available"] == true), "{listed:?}");
    let missing = listed[2]["missing"].to_string();
    assert!(missing.contains("sha256 differs"), "{missing}");

    let o = bin()
        .env("LIBERO_PRO2_ROOT", &root)
        .args(["check", "--tasks", "pro2/libero_goal/BASE/put_the_bowl_on_the_plate"])
        .output()
        .unwrap();
    assert!(o.status.success(), "the base instance builds from the checkout's BDDL: {}", stderr(&o));
    // The perturbed instances run their own config: S13 recolours its two targets at reset, D17
    // opens the gripper when the expert first closes it near the bowl.
    // S11 welds the checkout's model beside the bowl; S06 builds the bowl from it (no event).
    for (case, steps, expect) in
        [("S13", "1", "akita_black_bowl_1"), ("D17", "120", ""), ("S11", "1", "perturbation_s11_0")]
    {
        let trace = root.join(format!("{case}.jsonl"));
        let o = bin()
            .env("LIBERO_PRO2_ROOT", &root)
            .args(["rollout", "--task", &format!("pro2/libero_goal/{case}/put_the_bowl_on_the_plate")])
            .args(["--policy", "scripted", "--steps", steps, "--trace"])
            .arg(&trace)
            .output()
            .unwrap();
        assert!(o.status.success(), "{case}: {}", stderr(&o));
        let text = std::fs::read_to_string(&trace).unwrap();
        let last: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
        let events = last["perturbations"].as_array().unwrap_or_else(|| panic!("{case}: no events: {last}"));
        assert!(events.iter().all(|e| e["case"] == case) && events[0]["event"] == "start", "{events:?}");
        assert!(events.iter().any(|e| e["detail"].as_str().unwrap_or("").contains(expect)), "{events:?}");
    }
    let o = bin()
        .env("LIBERO_PRO2_ROOT", &root)
        .args(["check", "--tasks", "pro2/libero_goal/S06/put_the_bowl_on_the_plate"])
        .output()
        .unwrap();
    assert!(o.status.success(), "S06's replacement builds: {}", stderr(&o));
    let o = bin().env("LIBERO_PRO2_ROOT", root.join("nope")).args(["tasks", "--suite", "pro2"]).output().unwrap();
    let err = stderr(&o);
    assert!(!o.status.success() && err.trim_end().lines().count() == 1 && err.contains("LIBERO_PRO2_ROOT"), "{err}");
    std::fs::remove_dir_all(&root).unwrap();
}

/// The cases the runtime has, run by `eval` and `rollout` with the scripted expert, which walks
/// into their trigger (`task_phase`: the gripper within 0.15 m of the soup or the basket): each
/// perturbation's start and end recorded with its step, the same on one worker or two.
#[test]
fn perturbation_events_are_recorded_with_their_steps_on_any_jobs() {
    let dir = tmp("pro2-events");
    let tasks = "pro2/libero_object/D14/pick_up_the_alphabet_soup_and_place_it_in_the_basket,pro2/libero_object/D21/pick_up_the_alphabet_soup_and_place_it_in_the_basket";
    let records = |jobs: &str| {
        let out = dir.join(format!("jobs{jobs}"));
        let o = bin()
            .env_remove("LIBERO_PRO2_ROOT")
            .args([
                "eval",
                "--suite",
                "pro2",
                "--tasks",
                tasks,
                "--policy",
                "scripted",
                "--episodes",
                "2",
                "--seeds",
                "0",
            ])
            .args(["--max-steps", "80", "--jobs", jobs, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let mut lines: Vec<serde_json::Value> = std::fs::read_to_string(out.join("episodes.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        lines.sort_by_key(|r| (r["task"].to_string(), r["episode"].as_u64()));
        lines
            .into_iter()
            .map(|r| (r["task"].clone(), r["episode"].clone(), r["perturbations"].clone()))
            .collect::<Vec<_>>()
    };
    let one = records("1");
    assert_eq!(one.len(), 4);
    for (task, _, events) in &one {
        let events = events.as_array().unwrap_or_else(|| panic!("{task}: no perturbations recorded"));
        let start = events[0]["step"].as_u64().unwrap();
        assert!(events[0]["event"] == "start" && (5..60).contains(&start), "{task}: {events:?}");
        if task.as_str().unwrap().contains("/D14/") {
            assert_eq!((events[1]["step"].as_u64(), events[1]["event"].as_str()), (Some(start + 24), Some("end")));
        } else {
            assert!(events[0]["detail"].as_str().unwrap().starts_with("Please continue: "), "{events:?}");
        }
    }
    assert_eq!(records("2"), one, "the same events on two workers");

    // Its paper's layout: the leaderboards and the table by case id, beside its published rows.
    let run = dir.join("jobs1");
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(
        report.contains("## LIBERO-PRO 2.0 leaderboards") && report.contains("| Runtime (%) | Condition |"),
        "{report}"
    );
    assert!(report.contains("| D14 | execution | ") && report.contains("| D21 | language | "), "{report}");
    let o = bin().arg("compare").arg(&run).args(["--reference", "pro2"]).output().unwrap();
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success()
            && table.contains("| π₀.₅ | 60.5 | 58.1 | 86.6 | 88.9 | 77.5 | 94.2 | 73.8 | 93.3 | -19.5 |"),
        "{table}"
    );

    let trace = dir.join("trace.jsonl");
    let o = bin()
        .env_remove("LIBERO_PRO2_ROOT")
        .args(["rollout", "--task", "pro2/libero_object/D14/pick_up_the_alphabet_soup_and_place_it_in_the_basket"])
        .args(["--policy", "scripted", "--steps", "75", "--trace"])
        .arg(&trace)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let last: serde_json::Value =
        serde_json::from_str(std::fs::read_to_string(&trace).unwrap().lines().last().unwrap()).unwrap();
    assert_eq!(last["perturbations"][0]["case"], "D14", "{last}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A restatement reaches a remote policy: openpi's client sends it as the prompt from the first
/// decision that reads it, LIBERO's prompt before. The perturbation is data in a suite file, D21's
/// effect at a fixed step.
#[test]
fn a_restated_instruction_is_the_prompt_openpi_s_client_sends_from_then_on() {
    let dir = tmp("pro2-restate");
    let server = Server::start(&dir, "policy", &[]);
    let suite = dir.join("restated.toml");
    std::fs::write(
        &suite,
        r#"name = "restated"
[[task]]
id = "restated/put_the_bowl_on_the_plate"
base = "libero_goal/put_the_bowl_on_the_plate"
variations = [{ perturbation = { case = "D21", trigger = { step = 48 }, window = 0, effect = { restate = { instruction = "Please continue: {instruction}" } } } }]
"#,
    )
    .unwrap();
    let o = bin()
        .args(["eval", "--suite"])
        .arg(&suite)
        .args(["--episodes", "1", "--seeds", "0", "--max-steps", "55"])
        .args(["--jobs", "1", "--policy", &format!("openpi:{}?prompt=libero", server.url), "--out"])
        .arg(dir.join("run"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let prompts: Vec<String> =
        server.requests().iter().map(|r| r["keys"]["prompt"]["value"].as_str().unwrap().to_string()).collect();
    // Started before step 48; the observation taken after it is read at step 50.
    assert_eq!(prompts.len(), 11, "decisions at steps 0, 5, ..., 50");
    assert!(prompts[..10].iter().all(|p| p == "put the bowl on the plate"), "{prompts:?}");
    assert_eq!(prompts[10], "Please continue: Put the bowl on the plate");
    std::fs::remove_dir_all(&dir).unwrap();
}
