//! The openpi client and the remote world model and critic against `tools/openpi_test_server.py`,
//! a server that frames and encodes with the `openpi-client` package from PyPI (its own
//! `msgpack_numpy` and `websockets`), so wire compatibility is checked against openpi's encoder.
//! The first test to need it creates that Python environment in the user cache.

use std::path::Path;
use std::process::{Command, Output};

mod common;

use common::server::{Server, free_port, python};
use common::{bin, stderr, tmp};

use serde_json::Value;

const TASK: &str = "integral/task-bowl-next-to-ramekin-plate";

/// `eval` of `episodes` short episodes of the one test task, seed 0, one worker.
fn eval_command(policy: &str, out: &Path, episodes: usize) -> Command {
    let mut c = bin();
    c.args([
        "eval",
        "--suite",
        "integral",
        "--tasks",
        TASK,
        "--policy",
        policy,
        "--seeds",
        "0",
        "--max-steps",
        "10",
        "--jobs",
        "1",
        "--episodes",
    ])
    .arg(episodes.to_string())
    .arg("--out")
    .arg(out);
    c
}

fn eval(policy: &str, out: &Path, episodes: usize, extra: &[&str]) -> Output {
    eval_command(policy, out, episodes).args(extra).output().unwrap()
}

/// An array's dtype and shape, as the server logs them beside its values or digest.
fn kind(v: &Value) -> Value {
    serde_json::json!({"dtype": v["dtype"], "shape": v["shape"]})
}

fn episodes(dir: &Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("episodes.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn an_eval_episode_sends_what_openpi_s_libero_client_sends() {
    let dir = tmp("keys");
    let server = Server::start(&dir, "policy", &["--dtype", "f4"]);
    let out = dir.join("run");
    let o = eval(&format!("openpi:{}", server.url), &out, 2, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let eps = episodes(&out);
    assert_eq!(eps.len(), 2);
    for e in &eps {
        assert_eq!((e["error"].clone(), e["steps"].as_u64()), (Value::Null, Some(10)), "{e}");
    }
    let requests = server.requests();
    // 10 steps, 5 actions of each 10-action chunk executed: two requests an episode.
    assert_eq!(requests.len(), 4);
    let instruction = "Pick the akita black bowl next to the ramekin and place it on the plate";
    for r in &requests {
        let k = &r["keys"];
        assert_eq!(k.as_object().unwrap().len(), 4, "{k}");
        for image in ["observation/image", "observation/wrist_image"] {
            assert_eq!(kind(&k[image]), serde_json::json!({"dtype": "|u1", "shape": [224, 224, 3]}));
        }
        assert_eq!(kind(&k["observation/state"]), serde_json::json!({"dtype": "<f8", "shape": [8]}));
        assert_eq!(k["prompt"], serde_json::json!({"type": "str", "value": instruction}));
    }

    // LIBERO's file-name instruction, as openpi's LIBERO example sends it. This task is a
    // LIBERO-PRO Task variant: its file keeps the original task's name, so only the BDDL text
    // names the right bowl.
    let out = dir.join("libero-prompt");
    let o = eval(&format!("openpi:{}?prompt=libero", server.url), &out, 1, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let last = server.requests().pop().unwrap();
    assert_eq!(last["keys"]["prompt"]["value"], "pick up the black bowl next to the plate and place it on the plate");
}

#[test]
fn a_server_that_dies_mid_run_leaves_not_run_episodes_that_resume_runs() {
    let dir = tmp("dies");
    // Request 3 is the first of episode 1: the server dies while handling it.
    let port = free_port();
    let server = Server::start_on(&dir, "policy", port, &["--die-after", "3"]);
    let policy = format!("openpi:{}?connect_timeout=1", server.url);
    let out = dir.join("run");
    let o = eval(&policy, &out, 3, &[]);
    // The run goes on, records every episode, and ends with a summary and a non-zero exit.
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("2 episodes were not run (connection 2)") && stderr(&o).contains("--resume"),
        "{}",
        stderr(&o)
    );
    let eps = episodes(&out);
    assert_eq!(eps.len(), 3);
    assert!(eps[0]["error"].is_null() && eps[0]["steps"] == 10);
    let lost = eps[1]["error"].as_str().unwrap();
    assert!(lost.contains(&server.url) && lost.contains("connection was lost"), "{lost}");
    let gone = eps[2]["error"].as_str().unwrap();
    assert!(gone.contains("cannot connect within 1 s"), "{gone}");
    // The second it waited for the dead server is the episode's time, not 0.
    assert!(eps[2]["seconds"].as_f64().unwrap() >= 0.5, "{}", eps[2]);
    assert_eq!(
        (eps[0]["error_kind"].clone(), &eps[1]["error_kind"], &eps[2]["error_kind"]),
        (Value::Null, &Value::from("connection"), &Value::from("connection"))
    );
    // Not-run episodes are out of the rates: 1 finished episode, not 3.
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!((summary["tasks"][0]["episodes"].as_u64(), summary["tasks"][0]["not_run"].as_u64()), (Some(1), Some(2)));

    // The server is back: --resume runs the two episodes that were not run, and only those.
    drop(server);
    let _back = Server::start_on(&dir, "policy-back", port, &[]);
    let o = eval(&policy, &out, 3, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let eps = episodes(&out);
    assert_eq!(eps.len(), 5);
    assert!(eps[3..].iter().all(|e| e["error"].is_null() && e["steps"] == 10), "{eps:?}");

    // With --stop-on-error the run stops at the episode that could not be run, records nothing
    // for it, and keeps what finished.
    let server = Server::start(&dir, "policy-stop", &["--die-after", "3"]);
    let out = dir.join("stop");
    let o = eval(&format!("openpi:{}?connect_timeout=1", server.url), &out, 3, &["--stop-on-error"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("could not be run") && stderr(&o).contains("--resume"), "{}", stderr(&o));
    let eps = episodes(&out);
    assert_eq!(eps.len(), 1);
    assert!(eps[0]["error"].is_null());
}

#[test]
fn an_unreachable_server_fails_fast_with_nothing_recorded() {
    let dir = tmp("unreachable");
    let out = dir.join("run");
    let t0 = std::time::Instant::now();
    let o = eval(&format!("openpi:ws://127.0.0.1:{}?connect_timeout=1", free_port()), &out, 3, &[]);
    assert!(t0.elapsed().as_secs() < 30, "took {:?}", t0.elapsed());
    assert_eq!(o.status.code(), Some(4));
    let err = stderr(&o);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains("cannot connect within 1 s"), "{err}");
    assert!(std::fs::read_to_string(out.join("episodes.jsonl")).unwrap_or_default().is_empty());
}

#[test]
fn a_server_traceback_becomes_the_episode_error() {
    let dir = tmp("traceback");
    let server = Server::start(&dir, "policy", &["--fail-after", "2"]);
    let out = dir.join("run");
    let o = eval(&format!("openpi:{}", server.url), &out, 1, &[]);
    // A server error is not the policy's failure: the episode was not run.
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(stderr(&o).contains("1 episode was not run (server 1)"), "{}", stderr(&o));
    let error = episodes(&out)[0]["error"].as_str().unwrap().to_string();
    assert_eq!(episodes(&out)[0]["error_kind"], "server");
    assert!(
        error.contains("the server failed")
            && error.contains("Traceback")
            && error.contains("inference failed on purpose"),
        "{error}"
    );
}

#[test]
fn images_are_resized_as_openpi_client_resizes_them() {
    let dir = tmp("resize");
    let mut state = 12345u64;
    let data: Vec<u8> = (0..256 * 256 * 3)
        .map(|i| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((i / 3 % 256) as u64 ^ (state >> 59)) as u8
        })
        .collect();
    let raw = dir.join("upright.bin");
    std::fs::write(&raw, &data).unwrap();
    let ours = libero_policies::openpi::to_model_image(&libero_interface::RgbImage { width: 256, height: 256, data });
    // openpi's LIBERO example: obs[::-1, ::-1] on robosuite's bottom-up image, i.e. the upright
    // image mirrored left–right; then image_tools.resize_with_pad.
    let script = "import sys, numpy as np\nfrom openpi_client import image_tools\nimg = np.fromfile(sys.argv[1], dtype=np.uint8).reshape(256, 256, 3)\nout = image_tools.resize_with_pad(np.ascontiguousarray(img[:, ::-1]), 224, 224)\nsys.stdout.buffer.write(out.tobytes())";
    let o = Command::new(python()).args(["-c", script]).arg(&raw).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(o.stdout.len(), ours.data.len());
    let differing = o.stdout.iter().zip(&ours.data).filter(|(a, b)| a != b).count();
    assert_eq!(differing, 0, "{differing} of {} bytes differ from PIL", ours.data.len());
}

#[test]
fn remote_proposer_world_model_and_critic_compose_a_selection_loop() {
    let dir = tmp("select");
    let policy = Server::start(&dir, "proposer", &[]);
    let world_model = Server::start(&dir, "world-model", &["--role", "world_model"]);
    let critic = Server::start(&dir, "critic", &["--role", "critic"]);
    let out = dir.join("run");
    let spec = format!(
        "select:proposer=openpi:{},world_model={},critic={},k=4,condition=tracks",
        policy.url, world_model.url, critic.url
    );
    let o = eval(&spec, &out, 1, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = &episodes(&out)[0];
    assert!(e["error"].is_null(), "{e}");
    let decisions = e["decisions"].as_array().unwrap();
    assert_eq!(decisions.len(), 2);
    assert_eq!(decisions[0]["scores"].as_array().unwrap().len(), 4);
    assert_eq!(policy.requests()[0]["keys"]["num_samples"]["value"], 4);
    let wm = &world_model.requests()[0]["keys"];
    assert_eq!(wm["conditioning"]["value"], "tracks");
    assert_eq!(kind(&wm["candidates/tracks/agentview"]), serde_json::json!({"dtype": "<f4", "shape": [4, 7, 10, 2]}));
    assert_eq!(wm["observation/image"]["shape"], serde_json::json!([224, 224, 3]));
    let c = &critic.requests()[0]["keys"];
    // The test world model repeats the frame it was sent over the candidates' 10 steps.
    assert_eq!(kind(&c["frames/agentview"]), serde_json::json!({"dtype": "|u1", "shape": [4, 10, 224, 224, 3]}));
}

/// At `select:`'s defaults (k=20, horizon 5) a remote world model's reply is about 30 MB (2 views
/// × 20 × 5 × 224² × 3 bytes): over tungstenite's 16 MiB frame default, within the client's
/// stated limit (PROTOCOLS.md).
#[test]
fn a_remote_world_model_s_30_mb_reply_at_select_s_defaults_is_accepted() {
    let dir = tmp("select-defaults");
    let policy = Server::start(&dir, "proposer", &["--horizon", "5"]);
    let world_model = Server::start(&dir, "world-model", &["--role", "world_model"]);
    let critic = Server::start(&dir, "critic", &["--role", "critic"]);
    let out = dir.join("run");
    let spec = format!("select:proposer=openpi:{},world_model={},critic={}", policy.url, world_model.url, critic.url);
    let o = eval(&spec, &out, 1, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = &episodes(&out)[0];
    assert!(e["error"].is_null(), "{e}");
    let c = &critic.requests()[0]["keys"];
    assert_eq!(kind(&c["frames/agentview"]), serde_json::json!({"dtype": "|u1", "shape": [20, 5, 224, 224, 3]}));
    // Over a stated limit the reply is the world model's bad reply, naming the limit, not a
    // connection to retry.
    let spec = format!(
        "select:proposer=openpi:{},world_model={}?max_reply_mb=8,critic={}",
        policy.url, world_model.url, critic.url
    );
    let out = dir.join("limited");
    let o = eval(&spec, &out, 1, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = &episodes(&out)[0];
    assert_eq!(e["error_kind"], "bad_reply", "{e}");
    assert!(e["error"].as_str().unwrap().contains("over the 8 MiB this client accepts"), "{e}");
}

/// The server pings every second and drops a client that leaves a ping unanswered for a second
/// (openpi's: 20 s); a client idle for 4 s between requests (a long reset, a scene build) must
/// still be connected.
#[test]
fn an_idle_client_answers_the_server_s_pings() {
    use libero_policies::openpi::{Connection, Settings, wire};
    let dir = tmp("pings");
    let server = Server::start(&dir, "policy", &["--ping-interval", "1"]);
    let mut c = Connection::new(&server.url, Settings::default()).unwrap();
    c.ensure_connected().unwrap();
    assert_eq!(wire::get(c.metadata(), "role").and_then(|v| v.as_str()), Some("policy"));
    let obs = libero_interface::Observation {
        images: ["agentview", "wrist"]
            .iter()
            .map(|n| {
                (n.to_string(), libero_interface::RgbImage { width: 256, height: 256, data: vec![0; 256 * 256 * 3] })
            })
            .collect(),
        ..Default::default()
    };
    let request = wire::map(libero_policies::openpi::observation_entries(&obs, "pick").unwrap());
    c.request(&request).unwrap();
    std::thread::sleep(std::time::Duration::from_secs(4));
    let response = c.request(&request).expect("still connected after idling through four pings");
    assert_eq!(wire::array(&response, "actions").unwrap().shape, [10, 7]);
}

#[test]
fn a_chunk_shorter_than_the_replanning_interval_is_the_policy_s_bad_reply() {
    let dir = tmp("short");
    let server = Server::start(&dir, "policy", &["--horizon", "3"]);
    let out = dir.join("run");
    let o = eval(&format!("openpi:{}", server.url), &out, 1, &[]);
    // A policy failure is a result: recorded and counted. A run in which every episode was
    // the policy's error finishes, says so in one line and exits 1.
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("error: every episode ended in the policy's error (bad_reply 1)"), "{}", stderr(&o));
    assert!(out.join("report.md").exists());
    let e = &episodes(&out)[0];
    assert_eq!(e["error_kind"], "bad_reply");
    assert!(e["error"].as_str().unwrap().contains("a chunk of 3 actions, shorter than --replan 5"), "{e}");
}

#[test]
fn a_server_sending_6_d_actions_fails_every_episode_and_the_run_says_so() {
    let dir = tmp("six-d");
    let server = Server::start(&dir, "policy", &["--action-dim", "6"]);
    let out = dir.join("run");
    let o = eval(&format!("openpi:{}", server.url), &out, 2, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("every episode ended in the policy's error (") && err.contains(" 2)"), "{err}");
    let kinds: Vec<Value> = episodes(&out).iter().map(|e| e["error_kind"].clone()).collect();
    assert!(kinds.iter().all(|k| k == "bad_reply" || k == "invalid_action"), "{kinds:?}");
}

#[test]
fn an_api_key_is_sent_as_openpi_client_sends_it_and_server_timing_is_recorded() {
    let dir = tmp("api-key");
    let server = Server::start(&dir, "policy", &["--api-key", "sekret"]);
    let policy = format!("openpi:{}", server.url);
    // Without the key the server refuses the handshake: the run does not start, and does not
    // wait out the connect timeout (300 s) retrying an answer that was no.
    let t0 = std::time::Instant::now();
    let o = eval_command(&policy, &dir.join("refused"), 1).env_remove("OPENPI_API_KEY").output().unwrap();
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(t0.elapsed().as_secs() < 60, "refused at once, not retried: {:?}", t0.elapsed());
    assert!(
        stderr(&o).contains("refused the handshake (401 Unauthorized: Unauthorized); set OPENPI_API_KEY"),
        "{}",
        stderr(&o)
    );
    let out = dir.join("run");
    let o = eval_command(&policy, &out, 1).env("OPENPI_API_KEY", "sekret").output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let e = &episodes(&out)[0];
    // Two decisions of 12.5 ms each; the key is in no file of the run.
    assert!((e["server_seconds"].as_f64().unwrap() - 0.025).abs() < 1e-9, "{e}");
    assert!(!std::fs::read_to_string(out.join("run.json")).unwrap().contains("sekret"));
    assert!(std::fs::read_to_string(out.join("report.md")).unwrap().contains("of which the policy server inferred"));
}
