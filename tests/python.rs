//! The Python package (`python/`): built into a wheel with maturin, installed into a venv with
//! `gymnasium` and `mujoco==3.3.7` from PyPI (the wheel's libmujoco is the one it loads), and
//! driven by `tests/python/drop_in.py`: an openpi-style LIBERO loop whose images and states equal
//! the command line's, Gymnasium's `check_env`, a vector environment on threads equal to serial
//! ones, and bad input raising `ValueError`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{bin, stderr, tmp};

/// Pinned so the test is the same on every machine.
const PACKAGES: [&str; 4] = ["maturin==1.16.0", "gymnasium==1.4.0", "numpy==2.4.6", "mujoco==3.3.7"];

/// A venv in the user cache with the packages above (made on first use).
fn venv() -> PathBuf {
    let venv = libero_core::data::cache_dir().join("python-test-venv");
    let python = venv.join("bin").join("python");
    let marker = venv.join("installed.txt");
    if std::fs::read_to_string(&marker).ok().as_deref() != Some(PACKAGES.join(" ").as_str()) {
        let _ = std::fs::remove_dir_all(&venv);
        assert!(Command::new("python3").args(["-m", "venv"]).arg(&venv).status().unwrap().success(), "python3 -m venv");
        let ok = Command::new(&python).args(["-m", "pip", "install", "--quiet"]).args(PACKAGES).status().unwrap().success();
        assert!(ok, "cannot install {PACKAGES:?} into {}", venv.display());
        std::fs::write(&marker, PACKAGES.join(" ")).unwrap();
    }
    venv
}

/// Builds the wheel as `pip install` from the repository would, and installs it into `venv`.
fn install_wheel(venv: &Path) -> PathBuf {
    let out = tmp("wheel");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    // A target folder of its own: this test runs inside `cargo test`, which holds the workspace's.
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
    let wheel = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().path()).find(|p| p.extension().is_some_and(|e| e == "whl")).unwrap();
    assert!(wheel.file_name().unwrap().to_str().unwrap().contains("manylinux_2_35_x86_64"), "{}", wheel.display());
    let ok = Command::new(venv.join("bin").join("python")).args(["-m", "pip", "install", "--quiet", "--force-reinstall", "--no-deps"]).arg(&wheel).status().unwrap().success();
    assert!(ok, "pip install {}", wheel.display());
    wheel
}

#[test]
fn the_wheel_is_a_drop_in_for_libero_loops() {
    let task = "libero_goal/put_the_bowl_on_the_plate";
    let venv = venv();
    install_wheel(&venv);
    let dir = tmp("python-drop-in");
    // The command line's view of the same episode: init state 0's image, and a trace of actions.
    let o = bin().args(["render", "--task", task, "--size", "64", "--out"]).arg(dir.join("render")).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let mut actions: Vec<[f64; 7]> = vec![[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]; 10];
    actions.extend((0..20).map(|i| {
        let s = (i as f64 * 0.7).sin();
        [0.3 * s, -0.2 * s, 0.1, 0.05 * s, 0.0, -0.05, if i < 10 { -1.0 } else { 1.0 }]
    }));
    std::fs::write(dir.join("actions.json"), serde_json::to_string(&actions).unwrap()).unwrap();
    let spec = format!("replay:{}", dir.join("actions.json").display());
    let o = bin().args(["rollout", "--task", task, "--policy", &spec, "--wait", "0", "--size", "64", "--trace"]).arg(dir.join("trace.jsonl")).output().unwrap();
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
    assert!(out.contains("equal to rollout's") && out.contains("check_env passes") && out.contains("2 serial envs") && out.contains("CLI's message"), "{out}");
}
