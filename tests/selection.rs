//! World-model-guided selection with the offline stand-ins: the scripted proposer, the oracle
//! world model (the episode's own simulator) and the privileged critic.

mod common;

use std::path::PathBuf;

const TASK: &str = "integral/swap-alphabet-soup-basket";

fn rollout(policy: &str, name: &str) -> String {
    let trace = std::env::temp_dir().join(format!("libero-integral-selection-{}-{name}.jsonl", std::process::id()));
    let o = common::bin()
        .args(["rollout", "--task", TASK, "--policy", policy, "--steps", "40", "--trace"])
        .arg(&trace)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&trace).unwrap();
    std::fs::remove_file(PathBuf::from(&trace)).unwrap();
    text
}

/// Everything tried in the simulator is undone before the episode goes on: with noise-free
/// candidates, selection executes exactly what the expert alone does, bit for bit; also when
/// the candidates are planned 10 steps ahead and only 5 are executed (the expert goes on from
/// the executed part of its plan).
#[test]
fn imagined_rollouts_leave_no_trace_in_the_episode() {
    let alone = rollout("scripted", "alone");
    assert_eq!(alone.lines().count(), 41);
    for horizon in [5, 10] {
        let selected = rollout(
            &format!("select:proposer=scripted,world_model=oracle,critic=privileged,k=3,horizon={horizon}"),
            "selected",
        );
        assert!(alone == selected, "selection with horizon {horizon} changed the trajectory");
    }
}

/// Noisy candidates differ, the critic's scores are recorded, and the same episode gives the
/// same decisions.
#[test]
fn decisions_are_recorded_and_reproducible() {
    let dir = std::env::temp_dir().join(format!("libero-integral-selection-{}-eval", std::process::id()));
    let run = |out: &str| {
        let out = dir.join(out);
        let _ = std::fs::remove_dir_all(&out);
        let o = common::bin()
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
                "20",
                "--jobs",
                "1",
            ])
            .args(["--policy", "select:proposer=scripted:0.3,world_model=oracle,critic=privileged,k=4"])
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let line = std::fs::read_to_string(out.join("episodes.jsonl")).unwrap();
        let v: serde_json::Value = serde_json::from_str(line.lines().next().unwrap()).unwrap();
        v["decisions"].clone()
    };
    let a = run("a");
    let decisions = a.as_array().unwrap();
    assert_eq!(decisions.len(), 4);
    for d in decisions {
        let scores: Vec<f64> = d["scores"].as_array().unwrap().iter().map(|s| s.as_f64().unwrap()).collect();
        assert_eq!(scores.len(), 4);
        assert!(scores.windows(2).any(|w| w[0] != w[1]), "noisy candidates score differently: {scores:?}");
        let best = scores.iter().cloned().fold(f64::MIN, f64::max);
        assert_eq!(scores[d["chosen"].as_u64().unwrap() as usize], best);
    }
    assert_eq!(a, run("b"));
    std::fs::remove_dir_all(&dir).unwrap();
}
