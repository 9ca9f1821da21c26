//! The Python package (`python/`): built into a wheel with maturin, installed into a venv with
//! `gymnasium` and `mujoco==3.3.7` from PyPI (the wheel's libmujoco is the one it loads), and
//! driven by `tests/python/drop_in.py`: an openpi-style LIBERO loop whose images and states equal
//! the command line's, images drawn when read equal to those drawn at once, Gymnasium's
//! `check_env`, a vector environment on threads equal to serial ones, and bad input raising
//! `ValueError`; a script written against LIBERO's own API as openpi's LIBERO client uses it
//! (`tests/python/libero_main.py`), run unchanged through `python -m libero_integral.as_libero`
//! against the test policy server, and LIBERO's and LIBERO-Plus's API call by call
//! (`tests/python/libero_face.py`); and
//! `tests/python/lerobot_loop.py`, lerobot-eval's rollout loop on `libero_integral.lerobot`; and
//! `collect`'s datasets read back by pyarrow, pandas and PyAV (`tests/python/read_dataset.py`),
//! their frames checked against the wheel's renders of the same steps.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{bin, stderr, tmp};

/// Pinned so the test is the same on every machine; openpi-client with its own pins, for its
/// LIBERO loop and the test policy server; pyarrow, pandas and PyAV to read datasets back.
const PACKAGES: [&str; 10] = [
    "maturin==1.16.0",
    "gymnasium==1.4.0",
    "mujoco==3.3.7",
    "openpi-client==0.1.2",
    "websockets==15.0.1",
    "msgpack==1.1.0",
    "numpy==1.26.4",
    "pyarrow==17.0.0",
    "pandas==2.2.3",
    "av==14.2.0",
];

/// A venv in the user cache with the packages above (made on first use).
fn venv() -> PathBuf {
    static VENV: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    VENV.get_or_init(|| common::venv("python-test-venv", &PACKAGES)).clone()
}

/// Builds the wheel as `pip install` from the repository would and installs it into the venv,
/// once per test process.
fn installed() -> PathBuf {
    static DONE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        let venv = venv();
        install_wheel(&venv);
        venv
    })
    .clone()
}

/// The wheel `scripts/test.sh` built before the tests (`LIBERO_INTEGRAL_WHEEL`, into the
/// workspace's target folder, reusing its build), else one built here as `pip install` from the
/// repository would, into a target folder of its own (this test runs inside `cargo test`,
/// which holds the workspace's).
fn install_wheel(venv: &Path) -> PathBuf {
    let wheel = std::env::var_os("LIBERO_INTEGRAL_WHEEL").map(PathBuf::from).unwrap_or_else(|| build_wheel(venv));
    assert!(wheel.file_name().unwrap().to_str().unwrap().contains("manylinux_2_35_x86_64"), "{}", wheel.display());
    let ok = Command::new(venv.join("bin").join("python"))
        .args(["-m", "pip", "install", "--quiet", "--force-reinstall", "--no-deps"])
        .arg(&wheel)
        .status()
        .unwrap()
        .success();
    assert!(ok, "pip install {}", wheel.display());
    wheel
}

fn build_wheel(venv: &Path) -> PathBuf {
    let out = tmp("wheel");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let o = Command::new(venv.join("bin").join("maturin"))
        .args(["build", "--release", "--compatibility", "manylinux_2_35", "--auditwheel", "skip", "-m"])
        .arg(root.join("python/Cargo.toml"))
        .arg("-o")
        .arg(&out)
        .arg("--target-dir")
        .arg(root.join("target/python"))
        .output()
        .unwrap();
    assert!(o.status.success(), "maturin build: {}", stderr(&o));
    std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "whl"))
        .unwrap()
}

#[test]
fn the_wheel_is_a_drop_in_for_libero_loops() {
    let task = "libero_object/pick_up_the_alphabet_soup_and_place_it_in_the_basket";
    let venv = installed();
    let dir = tmp("python-drop-in");
    // The command line's view of the same episode: init state 0's image, and a trace of actions,
    // with the stream of eval's seed 0, episode 0 (what `env.seed(0)` and a first reset start).
    let stream = libero_core::run::start::episode_seed(task, 0, 0).to_string();
    let o = bin()
        .args(["render", "--task", task, "--size", "64", "--seed", &stream, "--out"])
        .arg(dir.join("render"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let mut actions: Vec<[f64; 7]> = vec![[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]; 10];
    actions.extend((0..20).map(|i| {
        let s = (i as f64 * 0.7).sin();
        [0.3 * s, -0.2 * s, 0.1, 0.05 * s, 0.0, -0.05, if i < 10 { -1.0 } else { 1.0 }]
    }));
    std::fs::write(dir.join("actions.json"), serde_json::to_string(&actions).unwrap()).unwrap();
    let spec = format!("replay:{}", dir.join("actions.json").display());
    let o = bin()
        .args([
            "rollout", "--task", task, "--policy", &spec, "--wait", "0", "--size", "64", "--seed", &stream, "--trace",
        ])
        .arg(dir.join("trace.jsonl"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let o = bin().args(["render", "--task", "libero_goal/nope", "--out"]).arg(dir.join("x")).output().unwrap();
    let unknown = stderr(&o).trim_end().trim_start_matches("error: ").to_string();
    std::fs::write(dir.join("errors.json"), serde_json::json!({ "unknown_task": unknown }).to_string()).unwrap();

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/drop_in.py");
    let o = Command::new(venv.join("bin").join("python"))
        .arg(script)
        .arg(task)
        .arg(dir.join("render/agentview.png"))
        .arg(dir.join("trace.jsonl"))
        .arg(dir.join("actions.json"))
        .arg(dir.join("errors.json"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("equal to rollout's")
            && out.contains("equal those read at once")
            && out.contains("check_env passes")
            && out.contains("2 serial envs")
            && out.contains("CLI's message"),
        "{out}"
    );
}

/// The test policy server on a free port, logging every request (values of small arrays, digests
/// of images).
struct Server(std::process::Child, u16, PathBuf);

impl Server {
    fn start(venv: &Path, log: PathBuf) -> Server {
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/openpi_test_server.py");
        let mut child = Command::new(venv.join("bin").join("python"))
            .arg(script)
            .args(["--port", &port.to_string(), "--log"])
            .arg(&log)
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        for _ in 0..300 {
            if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
                return Server(child, port, log);
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        let _ = child.kill();
        let _ = child.wait();
        panic!("the test server did not start");
    }

    fn requests(&self) -> Vec<serde_json::Value> {
        std::fs::read_to_string(&self.2)
            .unwrap_or_default()
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["keys"].clone())
            .collect()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// LIBERO's prompt differs from this task's BDDL text in words, not only in letter case.
const OPENPI_TASK: (&str, &str) = ("libero_goal/put_the_wine_bottle_on_top_of_the_cabinet", "2");

#[test]
fn a_libero_script_runs_unchanged_through_the_launcher_and_sends_what_eval_sends() {
    let (task, index) = OPENPI_TASK;
    let venv = installed();
    let dir = tmp("python-openpi");
    let theirs = Server::start(&venv, dir.join("eval.jsonl"));
    let o = bin()
        .args(["eval", "--suite", "libero_goal", "--tasks", task, "--episodes", "1", "--seeds", "0"])
        .args(["--max-steps", "10", "--jobs", "1", "--out"])
        .arg(dir.join("run"))
        .args(["--policy", &format!("openpi:ws://127.0.0.1:{}?prompt=libero", theirs.1)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let ours = Server::start(&venv, dir.join("python.jsonl"));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/libero_main.py");
    let o = Command::new(venv.join("bin").join("python"))
        .args(["-m", "libero_integral.as_libero", "--tasks", index])
        .arg(script)
        .args(["--port", &ours.1.to_string(), "--task-suite-name", "libero_goal", "--seed", "0", "--max-steps", "10"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let totals: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().last().unwrap()).unwrap();
    assert_eq!(totals["episodes"], 1, "--tasks keeps one task of the suite: {totals}");
    assert_eq!(totals["video_frames"], 20, "agentview read after every step, wait steps included: {totals}");
    let (a, b) = (theirs.requests(), ours.requests());
    assert_eq!(a.len(), 2, "10 steps, replanning every 5");
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x["prompt"], y["prompt"], "request {i}");
        assert_eq!(x["prompt"]["value"], "put the wine bottle on top of the cabinet", "LIBERO's task.language");
        for image in ["observation/image", "observation/wrist_image"] {
            assert_eq!(x[image]["sha256"], y[image]["sha256"], "request {i}: {image} byte for byte");
        }
        let (s, t) = (
            x["observation/state"]["values"].as_array().unwrap(),
            y["observation/state"]["values"].as_array().unwrap(),
        );
        for (u, v) in s.iter().zip(t) {
            assert!((u.as_f64().unwrap() - v.as_f64().unwrap()).abs() < 1e-9, "request {i}: state {s:?} vs {t:?}");
        }
    }
    // Bad input to the launcher: one line and exit 2.
    let o = Command::new(venv.join("bin").join("python"))
        .args(["-m", "libero_integral.as_libero", "--tasks", "x", "nope.py"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).starts_with("as_libero: --tasks takes task indices"), "{}", stderr(&o));
}

#[test]
fn libero_s_api_through_the_launcher_answers_as_libero_and_libero_plus_do() {
    let venv = installed();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/libero_face.py");
    for (flags, benchmark, says) in
        [(&[][..], "libero", "OffScreenRenderEnv"), (&["--plus"][..], "plus", "10030 variants")]
    {
        let o = Command::new(venv.join("bin").join("python"))
            .args(["-m", "libero_integral.as_libero"])
            .args(flags)
            .arg(&script)
            .arg(benchmark)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
        assert!(String::from_utf8_lossy(&o.stdout).contains(says));
    }
}

#[test]
fn a_lerobot_style_vector_loop_runs_on_rust_threads() {
    let venv = installed();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/lerobot_loop.py");
    // libero_object's task 0: the alphabet soup into the basket (a floor scene, cheaper frames
    // than a kitchen's).
    let o = Command::new(venv.join("bin").join("python")).arg(script).arg("0").output().unwrap();
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("equals serial episodes"));
}

/// A small collection: 2 tasks × 2 episodes at 128², files rotating at 0.1 MB. Floor scenes:
/// their frames cost half a kitchen's (no reflective table, BENCHMARKS.md).
fn collect(out: &Path, extra: &[&str]) -> Command {
    let mut c = bin();
    c.args([
        "collect",
        "--suite",
        "libero_object",
        "--tasks",
        "libero_object/pick_up_the_alphabet_soup_and_place_it_in_the_basket,libero_object/pick_up_the_cream_cheese_and_place_it_in_the_basket",
    ])
    .args(["--episodes", "2", "--seeds", "0", "--size", "128", "--max-file-mb", "0.1", "--out"])
    .arg(out)
    .args(extra);
    c
}

/// Every file of a dataset but its card (which quotes the command line), by path.
fn files(root: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(PathBuf, Vec<u8>)>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else if p.file_name().unwrap() != "README.md" {
                out.push((p.strip_prefix(root).unwrap().to_path_buf(), std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, &mut out);
    out.sort();
    out
}

#[test]
fn collect_writes_a_lerobot_dataset_that_independent_readers_read_back_the_same_on_any_jobs_and_after_a_kill() {
    let venv = installed();
    let dir = tmp("collect");
    let a = dir.join("a");
    // 80 steps an episode: enough frames for the files to rotate, and to run again.
    let short = ["--max-steps", "80"];
    let o = collect(&a, &[&short[..], &["--jobs", "2"]].concat()).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        a.join("data/chunk-000/file-001.parquet").exists() && a.join("videos/image/chunk-000/file-001.mp4").exists(),
        "files rotate"
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/read_dataset.py");
    let o = Command::new(venv.join("bin").join("python")).arg(script).arg(&a).output().unwrap();
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("simulated again"));
    let card = std::fs::read_to_string(a.join("README.md")).unwrap();
    assert!(card.contains("## Protocol fingerprint") && card.contains("MuJoCo 3.3.7"), "{card}");
    // On one worker, killed and resumed: the same dataset byte for byte as on two at once.
    killed_and_resumed_equals(&a, &dir.join("c"), &[&short[..], &["--jobs", "1"]].concat());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Kills a collection into `out` once its first group of files is committed, resumes it, and
/// checks the result equals the uninterrupted `whole`: no episode lost or duplicated.
fn killed_and_resumed_equals(whole: &Path, out: &Path, args: &[&str]) {
    let mut child = collect(out, args).stderr(std::process::Stdio::null()).spawn().unwrap();
    while !out.join("meta/libero-integral.json").exists() {
        assert!(child.try_wait().unwrap().is_none(), "collect ended before its first commit");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let o = collect(out, args).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "a dataset is not overwritten without --resume: {}", stderr(&o));
    let o = collect(out, &[args, &["--resume"]].concat()).output().unwrap();
    assert!(o.status.success() && stderr(&o).contains("already there"), "{}", stderr(&o));
    assert!(files(whole) == files(out), "a killed and resumed collection on 1 worker gives the dataset of 2 workers");
    // The card names the command as an uninterrupted run would (the arguments, no --resume).
    let card = std::fs::read_to_string(out.join("README.md")).unwrap();
    assert!(card.contains(&args.join(" ")) && !card.contains("--resume"), "{card}");
}

#[test]
fn collect_writes_lerobot_v2_1_one_file_per_episode_that_independent_readers_read_back_and_that_resumes() {
    let venv = installed();
    let dir = tmp("collect-v21");
    let a = dir.join("a");
    let args = ["--format", "lerobot-v2.1", "--max-steps", "40"];
    let o = collect(&a, &[&args[..], &["--jobs", "2"]].concat()).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        a.join("data/chunk-000/episode_000003.parquet").exists()
            && a.join("videos/chunk-000/wrist_image/episode_000003.mp4").exists()
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/read_dataset.py");
    let o = Command::new(venv.join("bin").join("python")).arg(script).arg(&a).output().unwrap();
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("read v2.1 dataset")
            && String::from_utf8_lossy(&o.stdout).contains("simulated again")
    );
    killed_and_resumed_equals(&a, &dir.join("c"), &[&args[..], &["--jobs", "1"]].concat());
    std::fs::remove_dir_all(&dir).unwrap();
}
