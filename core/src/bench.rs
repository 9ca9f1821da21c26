//! Throughput as the `bench` command and `cargo bench` measure it: control steps per second with
//! random actions from stored init states, physics only or with the named cameras rendered every
//! step (the command-line contract's definition), one environment per thread.

use std::collections::VecDeque;
use std::sync::{Arc, Barrier};
use std::time::Instant;

use libero_interface::{Observation, Policy};

use crate::observe::camera::{Drawing, Renderer};
use crate::run::start::{self, Start};
use crate::sim::{CompiledScene, Env, InitStates};
use crate::task::Task;

pub struct StepBench {
    pub cameras: Vec<String>,
    pub size: usize,
    pub steps: u32,
    pub jobs: usize,
    /// How the cameras draw (mesh simplification, static layer).
    pub drawing: Drawing,
}

pub struct StepRate {
    /// Summed over the jobs.
    pub steps_per_second: f64,
    /// Wall time of the timed steps, from when every environment is ready.
    pub seconds: f64,
}

/// Job `j` starts from init state `j` (modulo the states there are) with random stream `j`,
/// taking its actions from `make_policy(j)` reset with stream `j` (the command uses `random`);
/// all jobs run on the worker pool and are timed from when every environment is ready.
pub fn steps_per_second(
    task: &Task,
    scene: &Arc<CompiledScene>,
    states: &InitStates,
    bench: &StepBench,
    make_policy: &(dyn Fn(usize) -> Result<Box<dyn Policy>, String> + Sync),
) -> Result<StepRate, String> {
    if bench.jobs == 0 || bench.steps == 0 {
        return Err("a benchmark needs at least one job and one step".into());
    }
    // Every path out of a job passes the barrier once, so no job waits forever; each job holds
    // one pool worker until all are ready, so the pool runs them all at once.
    let ready = Barrier::new(bench.jobs);
    let mut spans = Vec::new();
    crate::run::pool::run(
        bench.jobs,
        0..bench.jobs,
        |_| (),
        |_, j| -> Result<(Instant, Instant), String> {
            let prepared = (|| -> Result<_, String> {
                let mut env = Env::new(scene.clone());
                let how = Start { init: j % states.rows, stream: j as u64, replan: 1, ..Start::default() };
                let started = start::start(&mut env, states, task, &how).map_err(|e| e.to_string())?;
                let mut renderer = if bench.cameras.is_empty() {
                    None
                } else {
                    Some(Renderer::with(&env, bench.size, bench.drawing).map_err(|e| e.to_string())?)
                };
                if let Some(r) = renderer.as_mut() {
                    r.set_agentview_noise(started.agentview_noise);
                }
                let mut policy = make_policy(j)?;
                policy.reset(&started.info, j as u64).map_err(|e| e.to_string())?;
                Ok((env, renderer, policy))
            })();
            ready.wait();
            let t0 = Instant::now();
            let (mut env, mut renderer, mut policy) = prepared?;
            let obs = Observation::default();
            let mut chunk = VecDeque::new();
            let mut render_err = None;
            for _ in 0..bench.steps {
                if chunk.is_empty() {
                    chunk.extend(policy.act(&obs).map_err(|e| e.to_string())?.actions);
                    if chunk.is_empty() {
                        return Err("the policy returned an empty chunk".into());
                    }
                }
                let action = chunk.pop_front().expect("the chunk is not empty");
                env.step(&action, |e| {
                    if let Some(r) = renderer.as_mut() {
                        for c in &bench.cameras {
                            if let Err(err) = r.render(e, c) {
                                render_err.get_or_insert(err.to_string());
                            }
                        }
                    }
                })
                .map_err(|e| e.to_string())?;
                if let Some(err) = render_err.take() {
                    return Err(err);
                }
            }
            Ok((t0, Instant::now()))
        },
        |_| false,
        |span| -> Result<(), String> {
            spans.push(span?);
            Ok(())
        },
    )?;
    let t0 = spans.iter().map(|s| s.0).min().expect("at least one job");
    let t1 = spans.iter().map(|s| s.1).max().expect("at least one job");
    let seconds = (t1 - t0).as_secs_f64();
    Ok(StepRate { steps_per_second: (bench.steps as usize * bench.jobs) as f64 / seconds, seconds })
}
