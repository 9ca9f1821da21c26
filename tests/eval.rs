//! `eval`, `report` and `compare` through the real binary on real LIBERO tasks.

mod common;

use std::path::Path;
use std::process::{Output, Stdio};

use common::{bin, data_root, patched_root, stderr, tmp};
use std::time::{Duration, Instant};

use serde_json::Value;

const SPATIAL: &str =
    "libero_spatial/pick_up_the_black_bowl_between_the_plate_and_the_ramekin_and_place_it_on_the_plate";
const GOAL: &str = "libero_goal/put_the_bowl_on_the_plate";

/// Two tasks × 2 seeds × 2 episodes, capped at 100 steps (random policies run to the cap, and a
/// longer one tests nothing more).
fn eval_args(out: &Path, policy: &str, jobs: &str) -> Vec<String> {
    [
        "eval",
        "--suite",
        "libero",
        "--tasks",
        &format!("{SPATIAL},{GOAL}"),
        "--policy",
        policy,
        "--episodes",
        "2",
        "--seeds",
        "0,1",
        "--max-steps",
        "100",
        "--jobs",
        jobs,
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([out.display().to_string()])
    .collect()
}

fn run(args: &[String]) -> Output {
    let o = bin().args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// (task, seed, episode, init_index, success, steps) of every episode, sorted by identity.
fn outcomes(dir: &Path) -> Vec<(String, u64, u64, u64, bool, u64)> {
    let mut v: Vec<_> = std::fs::read_to_string(dir.join("episodes.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let r: Value = serde_json::from_str(l).unwrap();
            (
                r["task"].as_str().unwrap().to_string(),
                r["seed"].as_u64().unwrap(),
                r["episode"].as_u64().unwrap(),
                r["init_index"].as_u64().unwrap(),
                r["success"].as_bool().unwrap(),
                r["steps"].as_u64().unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn eval_writes_the_contract_files_and_is_reproducible() {
    let (a, b) = (tmp("a"), tmp("b"));
    run(&eval_args(&a, "random:2", "2"));
    run(&eval_args(&b, "random:2", "1"));
    let oa = outcomes(&a);
    assert_eq!(oa.len(), 8);
    assert_eq!(oa, outcomes(&b), "the same run with 1 or 2 workers must give the same episodes");
    assert!(oa.iter().all(|o| o.5 > 0));
    // Seeds take consecutive blocks of init states.
    assert!(oa.iter().any(|o| o.1 == 1 && o.2 == 1 && o.3 == 3));

    let s: Value = serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    for key in ["policy", "suite", "seeds", "episodes_per_task", "tasks", "categories", "overall"] {
        assert!(s.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(s["episodes_per_task"], 4);
    for t in s["tasks"].as_array().unwrap() {
        for key in ["id", "category", "embodiment", "successes", "episodes", "rate", "wilson95", "per_seed"] {
            assert!(t.get(key).is_some(), "task summary lacks {key}");
        }
        let (r, w) = (t["rate"].as_f64().unwrap(), t["wilson95"].as_array().unwrap());
        assert!(w[0].as_f64().unwrap() <= r && r <= w[1].as_f64().unwrap());
        assert_eq!(t["per_seed"].as_array().unwrap().len(), 2);
    }
    let o = &s["overall"];
    let r = o["rate"].as_f64().unwrap();
    for key in ["ci95", "bootstrap95"] {
        let ci = o[key].as_array().unwrap();
        assert!(ci[0].as_f64().unwrap() <= r && r <= ci[1].as_f64().unwrap(), "{key} {ci:?} excludes {r}");
    }
    assert!(o.get("se").is_some() && o["per_seed"].as_array().unwrap().len() == 2);
    let report = std::fs::read_to_string(a.join("report.md")).unwrap();
    assert!(report.contains("## By category") && report.contains(SPATIAL));
    assert!(std::fs::read_to_string(a.join("categories.svg")).unwrap().starts_with("<svg"));
}

#[test]
fn an_interrupted_run_resumes_to_exactly_the_uninterrupted_episodes() {
    let (whole, cut) = (tmp("whole"), tmp("cut"));
    run(&eval_args(&whole, "random:5", "1"));

    let mut child =
        bin().args(eval_args(&cut, "random:5", "1")).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let file = cut.join("episodes.jsonl");
    let t0 = Instant::now();
    while std::fs::read_to_string(&file).map_or(0, |s| s.lines().count()) < 2 {
        assert!(t0.elapsed() < Duration::from_secs(300), "no episode finished");
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = outcomes(&cut).len();
    assert!(partial < 8, "the run finished before it could be interrupted");

    let refused = bin().args(eval_args(&cut, "random:5", "1")).output().unwrap();
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--resume"));
    let other = bin().args(eval_args(&cut, "zero", "1")).arg("--resume").output().unwrap();
    assert!(!other.status.success(), "resuming with another policy must be refused");

    let mut resume = eval_args(&cut, "random:5", "2");
    resume.push("--resume".into());
    run(&resume);
    assert_eq!(outcomes(&cut), outcomes(&whole));
}

#[test]
fn eval_records_videos_of_chosen_episodes() {
    let dir = tmp("videos");
    let args: Vec<String> = [
        "eval",
        "--suite",
        "libero",
        "--tasks",
        SPATIAL,
        "--policy",
        "zero",
        "--episodes",
        "2",
        "--seeds",
        "0,1",
        "--videos",
        "1",
        // The frames a GIF holds are LIBERO's; 40 are as good a test as 220.
        "--max-steps",
        "40",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([dir.display().to_string()])
    .collect();
    run(&args);
    let videos: Vec<String> =
        std::fs::read_dir(dir.join("videos")).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert_eq!(videos, [format!("{}_s0_e0.gif", SPATIAL.replace('/', "__"))], "only episode 0 of the first seed");
}

/// (shape, little-endian f64 values) of a float64 `.npy` inside an `.npz`.
fn npz_f64(path: &Path, name: &str) -> (Vec<usize>, Vec<f64>) {
    use std::io::Read;
    let mut zip = zip::ZipArchive::new(std::fs::File::open(path).unwrap()).unwrap();
    let mut bytes = Vec::new();
    zip.by_name(&format!("{name}.npy")).unwrap().read_to_end(&mut bytes).unwrap();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00", "{name}: NumPy format 1.0");
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
    assert!(header.contains("'descr': '<f8'"), "{name}: {header}");
    let shape = header.split("'shape': (").nth(1).unwrap().split(')').next().unwrap();
    let shape: Vec<usize> =
        shape.split(',').filter(|d| !d.trim().is_empty()).map(|d| d.trim().parse().unwrap()).collect();
    let values = bytes[10 + len..].chunks(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
    (shape, values)
}

#[test]
fn eval_exports_each_episode_with_actions_state_and_tracks() {
    let dir = tmp("export");
    let args: Vec<String> = [
        "eval",
        "--suite",
        "libero",
        "--tasks",
        GOAL,
        "--policy",
        "scripted",
        "--episodes",
        "1",
        "--seeds",
        "0",
        "--export",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([dir.display().to_string()])
    .collect();
    run(&args);
    let (_, _, _, _, success, steps) = outcomes(&dir)[0].clone();
    assert!(success, "the expert solves {GOAL}");
    let file = dir.join("episodes").join(format!("{}_s0_e0.npz", GOAL.replace('/', "__")));
    let t = steps as usize;
    let (shape, actions) = npz_f64(&file, "actions");
    assert_eq!(shape, [t, 7]);
    assert!(actions.iter().all(|a| (-1.0..=1.0).contains(a)));
    assert_eq!(npz_f64(&file, "joint_pos").0, [t, 7]);
    assert_eq!(npz_f64(&file, "state").0, [t, 8]);
    for (name, points) in [("tracks_agentview_gripper", 7), ("tracks_wrist_gripper", 7), ("tracks_wrist_grid", 25)] {
        let (shape, v) = npz_f64(&file, name);
        assert_eq!(shape, [t, points, 3], "{name}");
        // Visible points lie in the 256² image.
        assert!(
            v.chunks(3).filter(|p| p[2] == 1.0).all(|p| (0.0..=256.0).contains(&p[0]) && (0.0..=256.0).contains(&p[1])),
            "{name}"
        );
        assert!(v.chunks(3).any(|p| p[2] == 1.0), "{name}: some points are visible");
    }
    let (_, eef) = npz_f64(&file, "eef_pos");
    assert!(eef.iter().all(|x| x.is_finite()) && eef.len() == 3 * t);
}

#[test]
fn report_formats_and_compare() {
    let (a, b) = (tmp("ra"), tmp("rb"));
    run(&eval_args(&a, "random:1", "2"));
    run(&eval_args(&b, "zero", "2"));
    let csv = run(&["report".into(), a.display().to_string(), "--format".into(), "csv".into()]);
    let csv = String::from_utf8(csv.stdout).unwrap();
    assert!(csv.starts_with("task,category,embodiment,successes,episodes,rate,wilson_lo,wilson_hi,errors,not_run,base_suite,dimension,level\n"), "{csv}");
    assert_eq!(csv.lines().count(), 3);
    let latex =
        String::from_utf8(run(&["report".into(), a.display().to_string(), "--format".into(), "latex".into()]).stdout)
            .unwrap();
    assert!(latex.contains("\\begin{tabular}") && latex.contains("libero\\_goal"));
    let svg = tmp("cmp").join("cmp.svg");
    let cmp = run(&[
        "compare".into(),
        a.display().to_string(),
        b.display().to_string(),
        "--svg".into(),
        svg.display().to_string(),
    ]);
    let text = String::from_utf8(cmp.stdout).unwrap();
    assert!(text.contains("| random:1 |") && text.contains("| zero |"), "{text}");
    assert!(text.contains("probability of improvement"), "{text}");
    assert!(std::fs::read_to_string(svg).unwrap().contains("</svg>"));
}

/// One task, seed 0, `episodes` short episodes of the zero policy into `out`.
fn small_eval(out: &Path, episodes: usize, extra: &[&str]) -> Output {
    bin()
        .args([
            "eval",
            "--suite",
            "libero",
            "--tasks",
            GOAL,
            "--policy",
            "zero",
            "--seeds",
            "0",
            "--max-steps",
            "5",
            "--jobs",
            "1",
            "--episodes",
            &episodes.to_string(),
            "--out",
        ])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn lines(out: &Path) -> Vec<String> {
    std::fs::read_to_string(out.join("episodes.jsonl")).unwrap().lines().map(str::to_string).collect()
}

#[test]
fn a_torn_last_line_is_set_aside_and_resume_redoes_that_episode() {
    let out = tmp("torn").join("run");
    assert!(small_eval(&out, 2, &[]).status.success());
    let before = outcomes(&out);
    // A crash in the middle of writing the second record.
    let l = lines(&out);
    std::fs::write(out.join("episodes.jsonl"), format!("{}\n{}", l[0], &l[1][..l[1].len() / 2])).unwrap();
    assert!(run(&["report".into(), out.display().to_string()]).status.success(), "a reader leaves the torn line out");
    let o = small_eval(&out, 2, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("torn") && stderr(&o).contains("episodes.jsonl.torn"), "{}", stderr(&o));
    assert_eq!(outcomes(&out), before, "the redone episode is the same");
    assert_eq!(std::fs::read_to_string(out.join("episodes.jsonl.torn")).unwrap().trim_end(), &l[1][..l[1].len() / 2]);
}

#[test]
fn a_second_eval_on_the_same_out_is_refused() {
    let out = tmp("lock").join("run");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("lock"), std::process::id().to_string()).unwrap();
    let o = small_eval(&out, 1, &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("in use by another writer"), "{}", stderr(&o));
    assert!(!out.join("episodes.jsonl").exists());
    // An emptied lock (a full disk, another program) is refused too, never taken over: its
    // owner may be running.
    std::fs::write(out.join("lock"), "").unwrap();
    let o = small_eval(&out, 1, &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("names no writer") && stderr(&o).lines().count() == 1, "{}", stderr(&o));
    assert!(!out.join("episodes.jsonl").exists());
}

#[test]
fn report_refuses_conflicting_records_and_counts_agreeing_ones_once() {
    let out = tmp("conflict").join("run");
    assert!(small_eval(&out, 2, &[]).status.success());
    let l = lines(&out);
    std::fs::write(out.join("episodes.jsonl"), format!("{}\n{}\n{}\n", l[0], l[1], l[0])).unwrap();
    let s: Value = serde_json::from_slice(
        &run(&["report".into(), out.display().to_string(), "--format".into(), "json".into()]).stdout,
    )
    .unwrap();
    assert_eq!(s["tasks"][0]["episodes"], 2);
    let flipped = l[0].replace("\"success\":false", "\"success\":true").replace("\"steps\":5", "\"steps\":3");
    std::fs::write(out.join("episodes.jsonl"), format!("{}\n{}\n{flipped}\n", l[0], l[1])).unwrap();
    let o = bin().args(["report"]).arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("lines 1 and 3 record different outcomes"), "{}", stderr(&o));
    // An emptied run.json is a damaged run folder (bad input, 2), not an infrastructure failure.
    std::fs::write(out.join("run.json"), "").unwrap();
    let o = bin().args(["report"]).arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("run.json: not a run file"), "{}", stderr(&o));
}

#[test]
fn a_truncated_init_file_is_not_run_and_resume_runs_it_once_repaired() {
    let root = patched_root("truncated", &["init_files"]);
    let (suite, name) = GOAL.split_once('/').unwrap();
    let file = root.join("init_files").join(suite).join(format!("{name}.pruned_init.npz"));
    std::fs::create_dir_all(file.parent().unwrap()).unwrap();
    let real = data_root().join("init_files").join(suite).join(format!("{name}.pruned_init.npz"));
    let bytes = std::fs::read(&real).unwrap();
    std::fs::write(&file, &bytes[..bytes.len() / 3]).unwrap();
    let out = root.join("run");
    let eval = |extra: &[&str]| {
        bin()
            .args([
                "eval",
                "--suite",
                "libero",
                "--tasks",
                GOAL,
                "--policy",
                "zero",
                "--seeds",
                "0",
                "--max-steps",
                "5",
                "--jobs",
                "1",
                "--episodes",
                "2",
                "--out",
            ])
            .arg(&out)
            .args(extra)
            .env("LIBERO_INTEGRAL_DATA", &root)
            .output()
            .unwrap()
    };
    let o = eval(&[]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("2 episodes were not run (data 2)"), "{}", stderr(&o));
    let s: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!((s["tasks"][0]["episodes"].as_u64(), s["tasks"][0]["not_run"].as_u64()), (Some(0), Some(2)));
    assert!(std::fs::read_to_string(out.join("report.md")).unwrap().contains("2 episodes were not run"));
    // The data is repaired: --resume runs the two episodes.
    std::fs::copy(&real, &file).unwrap();
    let o = eval(&["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!((s["tasks"][0]["episodes"].as_u64(), s["tasks"][0]["not_run"].as_u64()), (Some(2), Some(0)));
}
