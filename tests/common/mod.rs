//! Shared by the integration tests: the real binary, temporary folders, and a real LIBERO task
//! loaded and started through the library's one episode start.
#![allow(dead_code)]

pub mod server;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;

use libero_core::data::DataRoot;
use libero_core::run::{Start, Started};
use libero_core::sim::Env;
use libero_core::task::{Registry, Task, Variation};

/// The `libero-integral` binary cargo built for these tests.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_libero-integral"))
}

/// An empty folder for one test, unique to this test process.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("libero-integral-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A venv `name` in the user cache holding exactly `packages` (pinned), made on first use and
/// made again when the pins change.
pub fn venv(name: &str, packages: &[&str]) -> PathBuf {
    let venv = libero_core::data::cache_dir().join(name);
    let python = venv.join("bin").join("python");
    let marker = venv.join("installed.txt");
    if std::fs::read_to_string(&marker).ok().as_deref() != Some(packages.join(" ").as_str()) {
        let _ = std::fs::remove_dir_all(&venv);
        assert!(Command::new("python3").args(["-m", "venv"]).arg(&venv).status().unwrap().success(), "python3 -m venv");
        let ok =
            Command::new(&python).args(["-m", "pip", "install", "--quiet"]).args(packages).status().unwrap().success();
        assert!(ok, "cannot install {packages:?} into {}", venv.display());
        std::fs::write(&marker, packages.join(" ")).unwrap();
    }
    venv
}

/// A `.npy` file as NumPy writes version 1.0.
pub fn npy(path: &Path, descr: &str, shape: &[usize], data: &[u8]) {
    let dims = shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ");
    let mut header = format!(
        "{{'descr': '{descr}', 'fortran_order': False, 'shape': ({dims}{}), }}",
        if shape.len() == 1 { "," } else { "" }
    );
    header.push_str(&" ".repeat((64 - (10 + header.len() + 1) % 64) % 64));
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(data);
    std::fs::write(path, out).unwrap();
}

/// The real data root (downloaded on first use).
pub fn data_root() -> PathBuf {
    DataRoot::locate().unwrap().root().to_path_buf()
}

/// A data root whose entries link to the real one, except those the test replaces.
pub fn patched_root(name: &str, replace: &[&str]) -> PathBuf {
    let real = data_root();
    let root = tmp(name);
    for entry in std::fs::read_dir(&real).unwrap() {
        let entry = entry.unwrap();
        let file_name = entry.file_name();
        if !replace.contains(&file_name.to_str().unwrap()) {
            std::os::unix::fs::symlink(entry.path(), root.join(&file_name)).unwrap();
        }
    }
    root
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Task `id` on `embodiment` with `variations` added (scene ones to its scene), started from init
/// state 0 with seed 0 as `rollout` starts it.
pub fn episode_for(id: &str, embodiment: &str, variations: &[Variation]) -> (Env, Started) {
    let data = DataRoot::locate().unwrap();
    let mut task = Registry::with_data(data.root()).task(id).unwrap();
    task.embodiment = embodiment.to_string();
    let mut extra = Vec::new();
    for v in variations {
        match v.clone() {
            Variation::Scene(v) => task.scene_variations.push(v),
            Variation::Episode(v) => extra.push(v),
        }
    }
    started(&data, &task, |_| Start { extra, ..Start::default() })
}

/// Episode `episode` of seed `seed` of a task as `eval --episodes per_seed` starts it (its init
/// state, pool entry and random stream: fixture placement).
pub fn eval_episode(id: &str, seed: u64, episode: usize, per_seed: usize) -> (Env, Started) {
    let data = DataRoot::locate().unwrap();
    let task = Registry::with_data(data.root()).task(id).unwrap();
    started(&data, &task, |states| Start::for_eval(&task, seed, episode, per_seed, states, 5))
}

/// The task loaded and started as `start` (given the number of init states) says.
fn started(data: &DataRoot, task: &Task, start: impl FnOnce(usize) -> Start) -> (Env, Started) {
    let (scene, states) = libero_core::run::load(data, task, 64).unwrap();
    let mut env = Env::new(Arc::new(scene));
    let started = libero_core::run::start(&mut env, &states, task, &start(states.rows)).unwrap();
    (env, started)
}

pub fn env_for(id: &str, embodiment: &str, variations: &[Variation]) -> Env {
    episode_for(id, embodiment, variations).0
}

/// Line 0 of a one-step `rollout` trace (the state after the init state is loaded) with `args`.
pub fn trace_line0(args: &[&str], name: &str) -> serde_json::Value {
    let dir = tmp(name);
    let trace = dir.join("t.jsonl");
    let mut all = vec!["rollout", "--policy", "zero", "--steps", "1", "--trace", trace.to_str().unwrap()];
    all.extend_from_slice(args);
    let o = bin().args(&all).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(std::fs::read_to_string(trace).unwrap().lines().next().unwrap()).unwrap()
}

/// The binary run with `args`, to its end.
pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

/// Mean absolute difference per channel between two 8-bit RGB PNGs of the same size.
pub fn png_mad(a: &Path, b: &Path) -> f64 {
    let read = |p: &Path| {
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb, "{}", p.display());
        (info.width, buf[..info.buffer_size()].to_vec())
    };
    let ((wa, da), (wb, db)) = (read(a), read(b));
    assert_eq!(wa, wb, "{} and {} differ in size", a.display(), b.display());
    da.iter().zip(&db).map(|(x, y)| (*x as f64 - *y as f64).abs()).sum::<f64>() / da.len() as f64
}
