//! Scoring world models: online in `select:` runs (`score=`) and offline with `wm-eval` on a
//! dataset `collect` wrote, against the project's test server as the remote world model and
//! critic (`tools/openpi_test_server.py`).

use std::collections::BTreeSet;
use std::path::Path;

mod common;

use common::server::Server;
use common::{bin, stderr, tmp};
use serde_json::Value;

const TASK: &str = "integral/swap-alphabet-soup-basket";

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn select_run(dir: &Path, name: &str, world_model: &str, critic: &str) -> Value {
    let out = dir.join(name);
    let o = bin()
        .args([
            "eval",
            "--suite",
            "integral",
            "--tasks",
            TASK,
            "--episodes",
            "1",
            "--seeds",
            "0",
            "--max-steps",
            "15",
            "--jobs",
            "1",
            "--policy",
        ])
        .arg(format!("select:proposer=scripted:0.3,world_model={world_model},critic={critic},k=3,horizon=5,score=all"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## World model predictions") && report.contains("Selection accuracy"), "{report}");
    summary(&out)["world_model"].clone()
}

/// With the oracle world model the predictions are the true futures: PSNR 100 dB, SSIM 1, and
/// a critic reading frames chooses over them as over the truth. A world model that adds noise
/// to the frame it was sent scores lower, and misleads the same critic.
#[test]
fn online_scores_are_perfect_for_the_oracle_and_lower_for_a_noisy_world_model() {
    let dir = tmp("wm-online");
    let critic = Server::start(&dir, "critic", &["--role", "critic"]);
    let noisy = Server::start(&dir, "noisy", &["--role", "world_model", "--noise", "40"]);
    let oracle = select_run(&dir, "oracle", "oracle", &critic.url);
    for view in ["agentview", "wrist"] {
        assert_eq!(oracle["metrics"][view]["psnr"]["mean"], 100.0, "{oracle}");
        assert!((oracle["metrics"][view]["ssim"]["mean"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    }
    assert_eq!(oracle["selection_accuracy"]["mean"], 1.0);
    assert_eq!(oracle["decisions"], 3);
    assert_eq!(oracle["scored_candidates"], 9);
    let worse = select_run(&dir, "noisy", &noisy.url, &critic.url);
    for view in ["agentview", "wrist"] {
        assert!(worse["metrics"][view]["psnr"]["mean"].as_f64().unwrap() < 30.0, "{worse}");
        assert!(worse["metrics"][view]["ssim"]["mean"].as_f64().unwrap() < 0.9, "{worse}");
    }
    assert!(worse["selection_accuracy"]["mean"].as_f64().unwrap() < 1.0, "{worse}");
    assert!(worse["regret"]["mean"].as_f64().unwrap() >= 0.0);
    // The privileged critic reads the true state: with the oracle, no regret.
    let privileged = select_run(&dir, "privileged", "oracle", "privileged");
    assert_eq!(
        (privileged["selection_accuracy"]["mean"].clone(), privileged["regret"]["mean"].clone()),
        (1.0.into(), 0.0.into())
    );
}

fn scores(out: &Path) -> Vec<Value> {
    let v: Value = serde_json::from_str(&std::fs::read_to_string(out.join("scores.json")).unwrap()).unwrap();
    v["world_models"].as_array().unwrap().clone()
}

/// Offline, on a dataset `collect` wrote: a remote world model answering the recorded future
/// scores perfectly; one repeating the frame it was sent scores exactly as the built-in
/// copy-last-frame; the oracle, which runs the episode again, is as good as the video codec
/// lets it be. The report pairs them on the same clips.
#[test]
fn offline_scores_of_the_true_future_are_perfect_and_of_the_last_frame_equal_copy_last_frame() {
    let dir = tmp("wm-offline");
    let dataset = dir.join("dataset");
    // Seed 1: the oracle must start each episode from the init state `collect` gave it, which
    // depends on the collection's episodes per seed (seed 0 would not tell).
    let o = bin()
        .args([
            "collect",
            "--suite",
            "integral",
            "--tasks",
            TASK,
            "--episodes",
            "1",
            "--seeds",
            "1",
            "--max-steps",
            "40",
            "--out",
        ])
        .arg(&dataset)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // A second writer of the dataset is refused, naming the one that holds it.
    std::fs::write(dataset.join("lock"), format!("{} elsewhere", std::process::id())).unwrap();
    let o = bin()
        .args([
            "collect",
            "--suite",
            "integral",
            "--tasks",
            TASK,
            "--episodes",
            "1",
            "--seeds",
            "1",
            "--max-steps",
            "40",
            "--resume",
            "--out",
        ])
        .arg(&dataset)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("in use by another writer") && stderr(&o).contains("on elsewhere"), "{}", stderr(&o));
    std::fs::remove_file(dataset.join("lock")).unwrap();
    // The recorded future as wm-eval decodes it, for the server's true-future mode.
    let d = libero_dataset::read::Recorded::open(&dataset).unwrap();
    let truth = dir.join("truth");
    std::fs::create_dir_all(&truth).unwrap();
    for e in &d.episodes {
        let frames = d.frames(&(e.from..e.from + e.len()).collect::<BTreeSet<_>>()).unwrap();
        for (v, view) in ["agentview", "wrist"].iter().enumerate() {
            let data: Vec<u8> = frames[v].values().flat_map(|f| f.data.iter().copied()).collect();
            common::npy(
                &truth.join(format!("episode_{}_{view}.npy", e.index)),
                "|u1",
                &[e.len(), d.size, d.size, 3],
                &data,
            );
        }
    }
    let future = Server::start(&dir, "future", &["--role", "world_model", "--truth", truth.to_str().unwrap()]);
    let last = Server::start(&dir, "last", &["--role", "world_model"]);
    let out = dir.join("scores");
    let o = bin()
        .args(["wm-eval", "--dataset"])
        .arg(&dataset)
        .args([
            "--world-model",
            "copy-last-frame",
            "--world-model",
            &future.url,
            "--world-model",
            &last.url,
            "--clips",
            "3",
            "--horizon",
            "6",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let all = scores(&out);
    let (copy, truth, repeat) = (&all[0], &all[1], &all[2]);
    assert_eq!(copy["clips"].as_array().unwrap().len(), 3);
    for view in ["agentview", "wrist"] {
        assert_eq!(truth["metrics"][view]["psnr"]["mean"], 100.0, "{truth}");
        assert!((truth["metrics"][view]["ssim"]["mean"].as_f64().unwrap() - 1.0).abs() < 1e-9);
        assert!(copy["metrics"][view]["psnr"]["mean"].as_f64().unwrap() < 40.0);
    }
    assert_eq!(repeat["metrics"], copy["metrics"]);
    assert_eq!(repeat["clips"], copy["clips"]);
    // What a remote world model is sent: the clip, the first frame at 224², the tracks.
    let keys = &future.requests()[0]["keys"];
    assert_eq!(keys["conditioning"]["value"], "tracks");
    assert_eq!(keys["candidates/tracks/agentview"]["shape"], serde_json::json!([1, 7, 6, 2]));
    assert_eq!(keys["observation/image"]["shape"], serde_json::json!([224, 224, 3]));
    assert_eq!(keys["clip/frame"]["value"], copy["clips"][0]["start"]);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| World model | PSNR ↑ Agent | PSNR ↑ Wrist | SSIM ↑ Agent | SSIM ↑ Wrist |"), "{report}");
    assert!(report.contains(&format!("| {} − copy-last-frame | agentview | psnr |", future.url)), "{report}");

    // The oracle added to the same --out (another conditioning is another world model, not
    // another protocol): the episode run again, its frames as drawn against the encoded ones
    // (H.264's loss is all that is left), on the same clips.
    let o = bin()
        .args(["wm-eval", "--dataset"])
        .arg(&dataset)
        .args([
            "--world-model",
            "ceiling=oracle",
            "--condition",
            "actions",
            "--jobs",
            "2",
            "--clips",
            "3",
            "--horizon",
            "6",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let all = scores(&out);
    assert_eq!(all.len(), 4);
    let oracle = &all[3];
    assert_eq!((oracle["world_model"].clone(), oracle["condition"].clone()), ("ceiling".into(), "actions".into()));
    for view in ["agentview", "wrist"] {
        let psnr = oracle["metrics"][view]["psnr"]["mean"].as_f64().unwrap();
        assert!(psnr > 38.0 && psnr < 100.0, "{oracle}");
    }
    // Resumed, the world models already scored are kept, not scored again; a second writer of
    // the same --out is refused.
    let o = bin()
        .args(["wm-eval", "--dataset"])
        .arg(&dataset)
        .args([
            "--world-model",
            "ceiling=oracle",
            "--condition",
            "actions",
            "--clips",
            "3",
            "--horizon",
            "6",
            "--resume",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success() && stderr(&o).contains("ceiling: already scored"), "{}", stderr(&o));
    assert_eq!(scores(&out), all);
    std::fs::write(out.join("lock"), format!("{}", std::process::id())).unwrap();
    let o = bin()
        .args(["wm-eval", "--dataset"])
        .arg(&dataset)
        .args(["--world-model", "copy-last-frame", "--clips", "3", "--horizon", "6", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("in use by another writer"), "{}", stderr(&o));
    std::fs::remove_file(out.join("lock")).unwrap();
    // Another protocol into the same --out is refused, in one line.
    let o = bin()
        .args(["wm-eval", "--dataset"])
        .arg(&dataset)
        .args(["--world-model", "copy-last-frame", "--horizon", "5", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("use another --out"), "{}", stderr(&o));

    // A remote world model that dies at its second clip: the clip it scored and the next world
    // model's row are kept, the run exits 4 naming where it stopped, and --resume goes on from
    // there on a server started again.
    let port = common::server::free_port();
    let dying = Server::start_on(&dir, "dying", port, &["--role", "world_model", "--die-after", "2"]);
    let flaky = format!("flaky={}", dying.url);
    let wm_eval = |out: &Path, models: &[&str], extra: &[&str]| {
        let mut c = bin();
        c.args(["wm-eval", "--dataset"]).arg(&dataset).args(["--clips", "3", "--horizon", "6"]);
        for m in models {
            c.args(["--world-model", m]);
        }
        c.args(extra).arg("--out").arg(out).output().unwrap()
    };
    let out = dir.join("stopped");
    let o = wm_eval(&out, &[&flaky, "copy-last-frame"], &[]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("flaky: 1 of 3 clips scored, stopped at clip"), "{}", stderr(&o));
    let kept = scores(&out);
    assert_eq!(kept[0]["clips"].as_array().unwrap().len(), 1);
    assert_eq!(kept[0]["stopped"]["error_kind"], "connection", "{}", kept[0]);
    assert_eq!(kept[1]["clips"], copy["clips"], "the next world model's row");
    assert!(std::fs::read_to_string(out.join("report.md")).unwrap().contains("**flaky is incomplete**"));
    drop(dying);
    let _again = Server::start_on(&dir, "again", port, &["--role", "world_model"]);
    let o = wm_eval(&out, &[&flaky, "copy-last-frame"], &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("flaky: 1 of 3 clips scored in"), "{}", stderr(&o));
    let all = scores(&out);
    let flaky = all.iter().find(|s| s["world_model"] == "flaky").unwrap();
    assert!(flaky["stopped"].is_null());
    assert_eq!(flaky["clips"], copy["clips"], "the repeated last frame, as copy-last-frame");
    assert_eq!(flaky["metrics"], copy["metrics"]);

    // A dataset's corrupt parquet and its missing video are corrupt data (exit 3), in one line
    // naming the file or the view.
    for (name, damage) in [("parquet", "data"), ("video", "videos")] {
        let copy_of = dir.join(format!("damaged-{name}"));
        copy_tree(&dataset, &copy_of);
        let file = files_under(&copy_of.join(damage)).into_iter().next().unwrap();
        if name == "parquet" {
            std::fs::write(&file, b"PAR1 not really").unwrap();
        } else {
            std::fs::remove_file(&file).unwrap();
        }
        let o = bin()
            .args(["wm-eval", "--dataset"])
            .arg(&copy_of)
            .args(["--world-model", "copy-last-frame", "--clips", "3", "--horizon", "6", "--out"])
            .arg(dir.join(format!("out-{name}")))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(3), "{name}: {}", stderr(&o));
        assert_eq!(stderr(&o).trim_end().lines().count(), 1, "{}", stderr(&o));
        if name == "video" {
            assert!(stderr(&o).contains("view is in none of its videos"), "{}", stderr(&o));
        }
    }
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_dir() {
            copy_tree(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

/// The files under `dir`, sorted.
fn files_under(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() { out.extend(files_under(&p)) } else { out.push(p) }
    }
    out.sort();
    out
}

#[test]
fn wm_eval_refuses_what_is_not_a_dataset_in_one_line() {
    let dir = tmp("wm-bad");
    std::fs::create_dir_all(&dir).unwrap();
    let o = bin()
        .args(["wm-eval", "--dataset"])
        .arg(&dir)
        .args(["--world-model", "copy-last-frame", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("is not a dataset collect wrote (no meta/info.json)"), "{}", stderr(&o));
    let o = bin()
        .args(["wm-eval", "--dataset"])
        .arg(&dir)
        .args(["--world-model", "dream", "--horizon", "0", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

/// `collect --prompt` and `eval`'s `?prompt=` are one choice: a dataset's task text is what an
/// evaluation with the same choice sends (libero_goal's "Open the middle layer of the drawer" is
/// LIBERO's "open the middle drawer of the cabinet").
#[test]
fn a_dataset_and_an_eval_with_the_same_prompt_choice_carry_the_same_prompt() {
    let dir = tmp("prompt-choice");
    let task = "libero_goal/open_the_middle_drawer_of_the_cabinet";
    let server = Server::start(&dir, "policy", &[]);
    let mut prompts = Vec::new();
    for choice in ["bddl", "libero"] {
        let dataset = dir.join(format!("data-{choice}"));
        let o = bin()
            .args(["collect", "--suite", "libero_goal", "--tasks", task, "--episodes", "1", "--max-steps", "5"])
            .args(["--size", "64", "--prompt", choice, "--out"])
            .arg(&dataset)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let stored = libero_dataset::read::Recorded::open(&dataset).unwrap().episodes[0].identity.instruction.clone();
        let card = std::fs::read_to_string(dataset.join("README.md")).unwrap();
        assert!(card.contains(&format!("Task texts: {choice} (")), "{card}");
        let before = server.requests().len();
        let o = bin()
            .args(["eval", "--suite", "libero_goal", "--tasks", task, "--episodes", "1", "--max-steps", "5"])
            .args(["--policy", &format!("openpi:{}?prompt={choice}", server.url), "--out"])
            .arg(dir.join(format!("eval-{choice}")))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let sent = server.requests()[before]["keys"]["prompt"]["value"].as_str().unwrap().to_string();
        assert_eq!(stored, sent, "{choice}");
        prompts.push(stored);
    }
    assert_ne!(prompts[0], prompts[1], "the two choices differ on this task: {prompts:?}");
}
