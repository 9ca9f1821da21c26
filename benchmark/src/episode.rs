//! LIBERO's episode protocol: wait with the dummy action, then query the policy, execute `replan`
//! actions of each chunk, and stop at the first step where the goal holds or at the step cap.

use std::collections::{BTreeMap, VecDeque};

use libero_interface::{Needs, Observation, Policy, TaskInfo};
use serde::{Deserialize, Serialize};

use crate::camera::Renderer;
use crate::env::{DUMMY_ACTION, Env};
use crate::predicates;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Protocol {
    /// Dummy actions before the policy starts (openpi and LeRobot wait 10).
    pub wait_steps: u32,
    /// Actions of each chunk executed before the policy is asked again (openpi: 5).
    pub replan: usize,
    /// Policy steps allowed after the wait (the task's cap).
    pub max_steps: u32,
}

/// One finished episode, as a line of `episodes.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub task: String,
    pub seed: u64,
    pub episode: usize,
    pub init_index: usize,
    pub success: bool,
    /// Policy steps taken (wait steps excluded).
    pub steps: u32,
    pub seconds: f64,
    pub error: Option<String>,
}

/// Which stored init state episode `episode` of seed `seed` uses, with `per_seed` episodes per
/// seed and `n_states` states in the file: seeds take consecutive blocks, wrapping around.
pub fn init_index(seed: u64, episode: usize, per_seed: usize, n_states: usize) -> usize {
    ((seed as usize).wrapping_mul(per_seed).wrapping_add(episode)) % n_states.max(1)
}

/// The random stream of an episode (fixtures, policy noise), from its identity alone (FNV-1a),
/// so it does not depend on worker threads or order.
pub fn episode_seed(task: &str, seed: u64, episode: usize) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in format!("{task}/{seed}/{episode}").bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// How an episode ended, before it is labelled with its identity.
pub struct Outcome {
    pub success: bool,
    pub steps: u32,
    pub error: Option<String>,
}

/// Runs the protocol on an environment that has been reset. `on_step(env, step, action)` sees
/// every policy step (after the action was applied); it may render.
pub fn run(
    env: &mut Env,
    mut renderer: Option<&mut Renderer>,
    policy: &mut dyn Policy,
    needs: &Needs,
    task: &TaskInfo,
    protocol: &Protocol,
    mut on_step: impl FnMut(&mut Env, u32, &[f64; 7]),
) -> Outcome {
    let fail = |steps, e: String| Outcome { success: false, steps, error: Some(e) };
    for _ in 0..protocol.wait_steps {
        if let Err(e) = env.step(&DUMMY_ACTION, |_| {}) {
            return fail(0, e.to_string());
        }
    }
    let mut images = BTreeMap::new();
    if let Some(r) = renderer.as_deref_mut() {
        for c in &needs.cameras {
            match r.render(env, c) {
                Ok(img) => {
                    images.insert(c.clone(), img);
                }
                Err(e) => return fail(0, e.to_string()),
            }
        }
    }
    let mut plan: VecDeque<[f64; 7]> = VecDeque::new();
    let mut step = 0u32;
    while step < protocol.max_steps {
        if plan.is_empty() {
            let obs = Observation { step, images: std::mem::take(&mut images), state: env.proprio().clone(), instruction: task.instruction.clone() };
            let chunk = match policy.act(&obs) {
                Ok(c) => c,
                Err(e) => return fail(step, format!("policy failed: {e}")),
            };
            if chunk.actions.is_empty() {
                break;
            }
            plan.extend(chunk.actions.into_iter().take(protocol.replan.max(1)));
        }
        let action = plan.pop_front().expect("plan is not empty");
        let mut render_err = None;
        let stepped = env.step(&action, |e| {
            if let Some(r) = renderer.as_deref_mut() {
                for c in &needs.cameras {
                    match r.render(e, c) {
                        Ok(img) => {
                            images.insert(c.clone(), img);
                        }
                        Err(err) => render_err = Some(err.to_string()),
                    }
                }
            }
        });
        if let Err(e) = stepped {
            return fail(step, e.to_string());
        }
        if let Some(e) = render_err {
            return fail(step, e);
        }
        step += 1;
        on_step(env, step, &action);
        let cs = &env.compiled;
        if (predicates::State { cs, data: env.data() }).all(&cs.scene.problem.goal) {
            return Outcome { success: true, steps: step, error: None };
        }
    }
    Outcome { success: false, steps: step, error: None }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_take_consecutive_blocks_of_init_states() {
        assert_eq!(init_index(0, 0, 10, 50), 0);
        assert_eq!(init_index(1, 3, 10, 50), 13);
        assert_eq!(init_index(5, 2, 10, 50), 2);
        assert_ne!(episode_seed("a", 0, 1), episode_seed("a", 1, 0));
        assert_eq!(episode_seed("libero_10/x", 2, 3), episode_seed("libero_10/x", 2, 3));
    }
}
