//! `cargo bench -p libero-integral`: control steps per second on LIVING_ROOM_SCENE2 (physics only
//! and with agentview + wrist at 256² rendered every step, 1 and 2 jobs) and `eval` episodes per
//! minute on a libero_spatial task (a physics-only random policy, and a random image policy whose
//! chunks run 5 actions per decision, as openpi's evaluations do), each the median of
//! `LIBERO_BENCH_RUNS` runs (default 3). `LIBERO_BENCH_TASK` and `LIBERO_BENCH_EVAL_TASK` pick
//! other tasks. Prints a Markdown table for `BENCHMARKS.md`.

use std::sync::Arc;
use std::time::Instant;

use libero_core::bench::{StepBench, steps_per_second};
use libero_core::data::DataRoot;
use libero_core::results::{EpisodeResult, RunDir};
use libero_core::run::eval::{self, Options, Progress};
use libero_core::run::preset::{Overrides, preset};
use libero_core::task::Registry;

// The command line's catalog, so the bench builds policies as `eval` does.
#[path = "../src/catalog.rs"]
mod catalog;

const STEP_TASK: &str = "libero_10/LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket";
const EVAL_TASK: &str =
    "libero_spatial/pick_up_the_black_bowl_between_the_plate_and_the_ramekin_and_place_it_on_the_plate";

struct Quiet;

impl Progress for Quiet {
    fn warn(&mut self, _: &str) {}
    fn note(&mut self, _: &str) {}
    fn start(&mut self, _: usize, _: usize) {}
    fn episode(&mut self, _: &EpisodeResult, _: usize, _: usize) {}
    fn finish(&mut self) {}
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn row(what: &str, runs: Vec<f64>) {
    let list: Vec<String> = runs.iter().map(|r| format!("{r:.1}")).collect();
    println!("| {what} | {} | **{:.1}** |", list.join(", "), median(runs));
}

/// Episodes per minute of a whole `eval` run (scene compilation included), as a user times it.
fn episodes_per_minute(data: &DataRoot, id: &str, policy: &str, episodes: usize, jobs: usize) -> f64 {
    let task = Registry::builtin().task(id).unwrap();
    let overrides = Overrides { episodes: Some(episodes), seeds: Some(vec![0]), ..Overrides::default() };
    let spec = preset("openpi").unwrap().spec(policy, &task.suite, std::slice::from_ref(&task), overrides);
    let dir = std::env::temp_dir().join(format!("libero-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let options = Options { jobs, resume: false, videos: 0, export: false, stop_on_error: true };
    let make = |worker| catalog::catalog().policy(policy, worker);
    let t0 = Instant::now();
    eval::run(data, &[task], &spec, &dir, &options, &make, &mut Quiet).unwrap();
    let rate = 60.0 * episodes as f64 / t0.elapsed().as_secs_f64();
    let results = RunDir::new(&dir).episodes().unwrap();
    assert!(
        results.iter().all(|r| r.error.is_none()),
        "an episode failed: {:?}",
        results.iter().find_map(|r| r.error.as_ref())
    );
    std::fs::remove_dir_all(&dir).unwrap();
    rate
}

fn main() {
    let runs: usize = std::env::var("LIBERO_BENCH_RUNS").ok().and_then(|r| r.parse().ok()).unwrap_or(3).max(1);
    let step_task = std::env::var("LIBERO_BENCH_TASK").unwrap_or_else(|_| STEP_TASK.into());
    let eval_task = std::env::var("LIBERO_BENCH_EVAL_TASK").unwrap_or_else(|_| EVAL_TASK.into());
    let data = DataRoot::locate().unwrap();
    let task = Registry::builtin().task(&step_task).unwrap();
    let (scene, states) = libero_core::run::load(&data, &task, 256).unwrap();
    let scene = Arc::new(scene);
    // As the `bench` command does: job J's `random` policy.
    let make = |j: usize| catalog::catalog().policy("random", j).map_err(|e| e.to_string());

    println!("{step_task}: control steps per second ({runs} runs)\n");
    println!("| cameras, jobs | runs | median |\n|---|---|---|");
    for (cameras, steps) in [(vec![], 200), (vec!["agentview".to_string(), "wrist".to_string()], 30)] {
        for jobs in [1, 2] {
            let bench = StepBench { cameras: cameras.clone(), size: 256, steps, jobs, drawing: Default::default() };
            let rates = (0..runs)
                .map(|_| steps_per_second(&task, &scene, &states, &bench, &make).unwrap().steps_per_second)
                .collect();
            let label = if cameras.is_empty() { "none".to_string() } else { "agentview + wrist 256²".to_string() };
            row(&format!("{label}, {jobs}"), rates);
        }
    }

    println!("\n{eval_task}: eval episodes per minute ({runs} runs, --replan 5)\n");
    println!("| policy, jobs, episodes | runs | median |\n|---|---|---|");
    for (policy, jobs, episodes) in
        [("random", 1, 2), ("random", 2, 4), ("random:0:cameras", 1, 1), ("random:0:cameras", 2, 2)]
    {
        let rates = (0..runs).map(|_| episodes_per_minute(&data, &eval_task, policy, episodes, jobs)).collect();
        row(&format!("`{policy}`, {jobs}, {episodes}"), rates);
    }
}
