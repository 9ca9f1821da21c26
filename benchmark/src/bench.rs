//! Throughput as the `bench` command and `cargo bench` measure it: control steps per second with
//! random actions from stored init states, physics only or with the named cameras rendered every
//! step (the command-line contract's definition), one environment per thread.

use std::collections::VecDeque;
use std::sync::{Arc, Barrier};
use std::time::Instant;

use libero_interface::{Observation, Policy};
use rand::SeedableRng;

use crate::camera::Renderer;
use crate::env::{CompiledScene, Env};
use crate::init_states::InitStates;

pub struct StepBench {
    pub cameras: Vec<String>,
    pub size: usize,
    pub steps: u32,
    pub jobs: usize,
    /// Render meshes simplified to this error in metres ([`crate::render_lod`]); 0 is exact.
    pub mesh_error_m: f32,
}

pub struct StepRate {
    /// Summed over the jobs.
    pub steps_per_second: f64,
    /// Wall time of the timed steps, from when every environment is ready.
    pub seconds: f64,
}

/// Job `j` starts from init state `j` (modulo the states there are) with its own random stream.
pub fn steps_per_second(scene: &Arc<CompiledScene>, states: &Arc<InitStates>, bench: &StepBench) -> Result<StepRate, String> {
    if bench.jobs == 0 || bench.steps == 0 {
        return Err("a benchmark needs at least one job and one step".into());
    }
    let start = Arc::new(Barrier::new(bench.jobs + 1));
    let workers: Vec<_> = (0..bench.jobs)
        .map(|j| {
            let (scene, states, start) = (scene.clone(), states.clone(), start.clone());
            let (cameras, size, steps, mesh_error_m) = (bench.cameras.clone(), bench.size, bench.steps, bench.mesh_error_m);
            std::thread::spawn(move || -> Result<(), String> {
                // Every path out of here passes the barrier once, so the timer never waits forever.
                let ready = (|| -> Result<_, String> {
                    let mut env = Env::new(scene);
                    env.reset_to_state(&states, j % states.rows, &mut rand_chacha::ChaCha8Rng::seed_from_u64(j as u64)).map_err(|e| e.to_string())?;
                    let renderer = if cameras.is_empty() { None } else { Some(Renderer::with_mesh_error(&env, size, mesh_error_m).map_err(|e| e.to_string())?) };
                    Ok((env, renderer))
                })();
                start.wait();
                let (mut env, mut renderer) = ready?;
                let mut policy = libero_policies::Random::new(j as u64);
                let obs = Observation::default();
                let mut chunk = VecDeque::new();
                let mut render_err = None;
                for _ in 0..steps {
                    if chunk.is_empty() {
                        chunk.extend(policy.act(&obs).map_err(|e| e.to_string())?.actions);
                    }
                    let action = chunk.pop_front().expect("a random chunk is never empty");
                    env.step(&action, |e| {
                        if let Some(r) = renderer.as_mut() {
                            for c in &cameras {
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
                Ok(())
            })
        })
        .collect();
    start.wait();
    let t0 = Instant::now();
    for w in workers {
        w.join().map_err(|_| "a benchmark worker panicked")??;
    }
    let seconds = t0.elapsed().as_secs_f64();
    Ok(StepRate { steps_per_second: (bench.steps as usize * bench.jobs) as f64 / seconds, seconds })
}
