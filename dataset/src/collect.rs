//! `collect`: a policy (the scripted expert by default) run over a suite's (task, seed,
//! episode) grid on the worker pool, every episode recorded and written in grid order, whatever
//! `--jobs` is, so the same command gives the same dataset.

use std::collections::{BTreeMap, BTreeSet};

use libero_core::data::DataRoot;
use libero_core::run::episode::{self, Protocol};
use libero_core::run::scenes::{Parts, SceneCache, Slot};
use libero_core::run::{Start, start};
use libero_core::task::Task;
use libero_interface::{Needs, Policy, PolicyError};

use crate::record::{Recorder, Recording};
use crate::writer::{DatasetWriter, Identity, WriteError};

#[derive(Debug, thiserror::Error)]
pub enum CollectError {
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error("{task}, seed {seed}, episode {episode}: {message}")]
    Episode { task: String, seed: u64, episode: usize, message: String },
}

/// What a collection runs.
pub struct Plan<'a> {
    pub tasks: &'a [Task],
    pub seeds: &'a [u64],
    pub episodes: usize,
    pub wait: u32,
    pub replan: usize,
    pub success_only: bool,
    pub drop_noops: bool,
    pub jobs: usize,
    pub size: usize,
    pub joints: usize,
}

/// What a collection did.
#[derive(Debug, Default)]
pub struct Collected {
    pub kept: usize,
    pub left_out: usize,
    pub frames: usize,
    pub already: usize,
}

type Done = (usize, Result<(Recording, Identity), CollectError>);

/// Runs and records episode `e` of `seed` on the worker's `slot`, keeping the images of the
/// frames in `keep` as drawn. `collect` keeps none; `wm-eval`'s oracle runs a recorded episode
/// again (episodes are deterministic) and keeps its clips' futures.
pub fn record_episode(cache: &SceneCache, slot: &mut Option<Slot>, policy: &mut dyn Policy, plan: &Plan, task: &Task, seed: u64, e: usize, keep: &BTreeSet<usize>) -> Result<(Recording, Identity), String> {
    cache.prepare(slot, task).map_err(|err| err.message)?;
    let s = slot.as_mut().expect("slot was just prepared");
    let needs: Needs = policy.needs();
    // The policy's own images, if it asks for any, come from a renderer apart from the recording's.
    let policy_size = (!needs.cameras.is_empty()).then_some(needs.image_size);
    let Parts { env, states, policy: renderer, recording, .. } = s.parts(policy_size, Some(plan.size)).map_err(|err| err.message)?;
    let how = Start::for_eval(task, seed, e, plan.episodes, states.rows, plan.replan);
    let started = start(env, states, task, &how).map_err(|err| err.to_string())?;
    policy.reset(&started.info, started.stream).map_err(|err| format!("policy failed at reset: {err}"))?;
    let mut recorder = Recorder::new(env, recording.expect("asked for"), 20.0, plan.joints, plan.drop_noops)?.keeping(keep.clone());
    let protocol = Protocol { wait_steps: plan.wait, replan: plan.replan, max_steps: task.max_steps };
    let out = episode::run(env, renderer, policy, &needs, &started, &protocol, &mut recorder);
    if let Some(err) = out.error.filter(|e| !e.kind.is_policy_fault()) {
        return Err(err.message);
    }
    let rec = recorder.finish()?;
    let id = Identity { task: task.id.clone(), instruction: started.info.instruction.clone(), seed, episode: e, init_index: started.init_index, variant: how.variant, success: out.success };
    Ok((rec, id))
}

/// Runs the plan into `writer`, one policy per worker from `make_policy`.
pub fn collect(data: &DataRoot, plan: &Plan, writer: &mut DatasetWriter, make_policy: &(dyn Fn(usize) -> Result<Box<dyn Policy>, PolicyError> + Sync), mut progress: impl FnMut(usize, usize, &Identity)) -> Result<Collected, CollectError> {
    let grid: Vec<(usize, &Task, u64, usize)> = plan
        .tasks
        .iter()
        .flat_map(|t| plan.seeds.iter().flat_map(move |&s| (0..plan.episodes).map(move |e| (t, s, e))))
        .enumerate()
        .map(|(i, (t, s, e))| (i, t, s, e))
        .collect();
    let mut collected = Collected::default();
    let todo: Vec<_> = grid.iter().filter(|(_, t, s, e)| !writer.has(&t.id, *s, *e)).copied().collect();
    collected.already = grid.len() - todo.len();
    let total = todo.len();
    let mut policies = Vec::new();
    for w in 0..plan.jobs.max(1) {
        let mut p = make_policy(w)?;
        p.connect()?;
        policies.push(std::sync::Mutex::new(Some(p)));
    }
    let policies_size = policies[0].lock().unwrap().as_ref().map_or(1, |p| p.needs().image_size);
    // Episodes finish out of order on several workers; they are written in grid order.
    let order: Vec<usize> = todo.iter().map(|(i, ..)| *i).collect();
    let mut next = 0;
    let mut waiting: BTreeMap<usize, Result<(Recording, Identity), CollectError>> = BTreeMap::new();
    let mut failure = None;
    let cache = SceneCache::new(data, plan.size.max(policies_size));
    libero_core::run::pool::run(
        plan.jobs,
        todo.iter().copied(),
        |w| (policies[w].lock().unwrap().take().expect("one policy per worker"), None::<Slot>),
        |(policy, slot), (i, task, seed, e)| -> Done {
            let r = record_episode(&cache, slot, policy.as_mut(), plan, task, seed, e, &BTreeSet::new()).map_err(|message| CollectError::Episode { task: task.id.clone(), seed, episode: e, message });
            (i, r)
        },
        |(_, r)| r.is_err(),
        |(i, r)| -> Result<(), CollectError> {
            waiting.insert(i, r);
            while next < order.len() {
                let Some(r) = waiting.remove(&order[next]) else { break };
                next += 1;
                match r {
                    Err(e) => {
                        failure.get_or_insert(e);
                    }
                    Ok((rec, id)) => {
                        if plan.success_only && !id.success {
                            writer.skip(&id);
                            collected.left_out += 1;
                        } else {
                            writer.append(&rec, &id)?;
                            collected.kept += 1;
                            collected.frames += rec.frames;
                        }
                        progress(next, total, &id);
                    }
                }
            }
            Ok(())
        },
    )?;
    writer.commit()?;
    match failure {
        Some(e) => Err(e),
        None => Ok(collected),
    }
}
