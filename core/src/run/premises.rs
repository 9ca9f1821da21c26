//! Premise certification: whether a task's BDDL `:init` facts (On, In, Open, Close, TurnOn) hold
//! once an init state has settled. A stored init state is a layout LIBERO's samplers drew; the
//! facts its BDDL states about it are what the task's instruction takes for granted ("the bowl on
//! the ramekin"). A physics build that no longer settles a state the way LIBERO's did breaks a
//! premise long before it changes a success rate (MuJoCo 3.4 drops a libero_spatial bowl off
//! its ramekin during reset: that task falls from 98 % to 12 %), so `check --premises` reports
//! every fact that fails, and a run's fingerprint keeps a digest of the results.
//!
//! Settling is LIBERO's evaluation start: `reset`, `set_init_state`, then [`SETTLE_STEPS`] dummy
//! actions (`num_steps_wait` of LIBERO's, openpi's and LeRobot's evaluation loops); the facts are
//! read as LIBERO's predicates read the goal after a step, except an object's placement on a
//! table or floor region, which is read as its distance from the region ([`PLACEMENT_SLACK_M`]).

use std::collections::BTreeSet;
use std::sync::Arc;

use sha2::{Digest, Sha256};

use crate::data::DataRoot;
use crate::run::perturb::{Effect, Placement, Trigger};
use crate::run::start::{Start, StartError, episode_seed, init_index, load, start};
use crate::sim::predicates::{self, State};
use crate::sim::{DUMMY_ACTION, Env, EnvError, InitStates};
use crate::task::{EpisodeVariation, Task};

/// Dummy actions after the init state before the facts are read.
pub const SETTLE_STEPS: u32 = 10;

/// How far outside its region a placed object may have settled. `On(object, table region)` is
/// where LIBERO's sampler put the object, not a state LIBERO's `On` can confirm (its height test
/// wants the origin 4.5 cm above the region's site), so it is read as a distance: over LIBERO's
/// 130 tasks × 50 states, 99.9 % of placed objects settle within 2.1 cm of their region, and
/// those beyond 5 cm are the states where an object is thrown (`docs/src/certify.md`).
pub const PLACEMENT_SLACK_M: f64 = 0.05;

/// Why premises could not be checked (not a finding: the task did not get that far).
#[derive(Debug, thiserror::Error)]
pub enum PremiseError {
    #[error(transparent)]
    Start(#[from] StartError),
    #[error(transparent)]
    Step(#[from] EnvError),
    #[error(transparent)]
    Fact(#[from] predicates::PredicateError),
}

/// A fact of `:init` that does not hold after init state `init` settled.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    pub init: usize,
    pub fact: String,
    /// How it fails: a placement's distance from its region, or that the predicate is false.
    pub detail: String,
}

/// One task's premises over the init states checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Premises {
    pub task: String,
    /// The init states checked, in order.
    pub inits: Vec<usize>,
    /// Facts evaluated per init state.
    pub facts: usize,
    /// Facts left out: they name an object the task's own variation moves on purpose (LIBERO-PRO's
    /// swap and position, LIBERO-PRO 2.0's static moves, swaps and risers), so their failure
    /// would be the perturbation, not a broken premise.
    pub moved: Vec<String>,
    pub failed: Vec<Finding>,
}

impl Premises {
    pub fn holds(&self) -> bool {
        self.failed.is_empty()
    }
}

/// The start of init state `init` that premises are read from: on the random stream of seed 0's
/// episode `init` (fixture placement), the same for a check and for every run's digest.
fn start_of(task: &Task, init: usize) -> Start {
    Start { init, variant: 0, stream: episode_seed(&task.id, 0, init), ..Start::default() }
}

/// Settles each of `inits` on `env` (of `task`'s scene) and evaluates the task's `:init` facts.
pub fn check(env: &mut Env, states: &InitStates, task: &Task, inits: &[usize]) -> Result<Premises, PremiseError> {
    let problem = &env.scene().problem;
    predicates::validate(&env.compiled, &problem.init)?;
    // LIBERO-PRO 2.0's static cases move (or raise) objects at reset on purpose too.
    let goal = crate::task::goal::Goal::of(problem, env.scene().class.workspace);
    let staged: Vec<String> = task
        .variations
        .iter()
        .filter_map(|v| match v {
            EpisodeVariation::Perturbation(p) if p.trigger == Trigger::Reset => Some(&p.effect),
            _ => None,
        })
        .flat_map(|effect| match effect {
            Effect::Move { object, .. } | Effect::Place { at: Placement::Under { of: object, .. }, .. } => {
                goal.resolve(object)
            }
            Effect::Swap { a, b } => [goal.resolve(a), goal.resolve(b)].concat(),
            _ => vec![],
        })
        .collect();
    let moved_objects: Vec<&str> = task
        .variations
        .iter()
        .flat_map(|v| match v {
            EpisodeVariation::Swap { a, b } => vec![a.as_str(), b.as_str()],
            EpisodeVariation::Position { object, .. } => vec![object.as_str()],
            _ => vec![],
        })
        .chain(staged.iter().map(String::as_str))
        .collect();
    let (kept, moved): (Vec<_>, Vec<_>) =
        problem.init.iter().cloned().partition(|a| !a.args.iter().any(|x| moved_objects.contains(&x.as_str())));
    let mut failed = Vec::new();
    for &init in inits {
        start(env, states, task, &start_of(task, init))?;
        for _ in 0..SETTLE_STEPS {
            env.step(&DUMMY_ACTION, |_| {})?;
        }
        let state = State { cs: &env.compiled, data: env.data() };
        for a in &kept {
            let broken = match state.outside_region(a) {
                Some(out) if out > PLACEMENT_SLACK_M => Some(format!("{:.3} m outside the region", out)),
                Some(_) => None,
                None => (!state.holds(a)).then(|| "LIBERO's predicate is false".to_string()),
            };
            if let Some(detail) = broken {
                failed.push(Finding { init, fact: a.to_string(), detail });
            }
        }
    }
    Ok(Premises {
        task: task.id.clone(),
        inits: inits.to_vec(),
        facts: kept.len(),
        moved: moved.iter().map(|a| a.to_string()).collect(),
        failed,
    })
}

/// The init states a run's episodes of `task` use: its `seeds` × `per_seed` episodes mapped by
/// [`init_index`], in order, once each.
pub fn inits_of_run(seeds: &[u64], per_seed: usize, n_states: usize) -> Vec<usize> {
    let set: BTreeSet<usize> =
        seeds.iter().flat_map(|&s| (0..per_seed).map(move |e| init_index(s, e, per_seed, n_states))).collect();
    set.into_iter().collect()
}

/// The premises of a run's `tasks` on the init states its episodes use, checked on `jobs`
/// workers, in task order. A task that cannot be loaded or started gets its error instead (its
/// episodes will be recorded as not run).
pub fn of_run(
    data: &DataRoot,
    tasks: &[Task],
    seeds: &[u64],
    per_seed: usize,
    jobs: usize,
) -> Vec<(String, Result<Premises, String>)> {
    let mut out: Vec<(usize, String, Result<Premises, String>)> = Vec::new();
    let _ = crate::run::pool::run(
        jobs,
        tasks.iter().enumerate(),
        |_| (),
        |_, (i, task)| {
            let checked = (|| -> Result<Premises, String> {
                let (scene, states) = load(data, task, 64).map_err(|e| e.to_string())?;
                let mut env = Env::new(Arc::new(scene));
                check(&mut env, &states, task, &inits_of_run(seeds, per_seed, states.rows)).map_err(|e| e.to_string())
            })();
            (i, task.id.clone(), checked)
        },
        |_| false,
        |r| -> Result<(), std::convert::Infallible> {
            out.push(r);
            Ok(())
        },
    );
    out.sort_by_key(|(i, _, _)| *i);
    out.into_iter().map(|(_, id, r)| (id, r)).collect()
}

/// [`digest`] of [`of_run`]'s results; `None` when some task could not be checked (its data
/// failed), so that a run whose data is repaired can resume: a fingerprint without a digest is
/// not compared.
pub fn digest_of_run(results: &[(String, Result<Premises, String>)]) -> Option<String> {
    let checked: Option<Vec<&Premises>> = results.iter().map(|(_, r)| r.as_ref().ok()).collect();
    checked.map(digest)
}

/// sha256 of premise results, one line per task (`task inits facts` and each failed
/// `init fact`), in the order given: equal exactly when the same facts failed on the same states
/// (a placement's distance is left out, so only a fact that breaks or heals changes it).
pub fn digest<'a>(results: impl IntoIterator<Item = &'a Premises>) -> String {
    let mut h = Sha256::new();
    for p in results {
        h.update(format!("{} {:?} {}\n", p.task, p.inits, p.facts));
        for f in &p.failed {
            h.update(format!("  {} {}\n", f.init, f.fact));
        }
    }
    format!("{:x}", h.finalize())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::fixture;
    use crate::task::Registry;

    #[test]
    fn a_settled_premise_holds_and_a_broken_one_is_named() {
        // The fixture's BDDL says `(On bowl_1 plate_1)` at the start.
        let task = Task { variations: vec![], ..Registry::builtin().task("libero_goal/turn_on_the_stove").unwrap() };
        let mut env = Env::new(fixture::compiled());
        let on = check(&mut env, &fixture::states(0.0), &task, &[0]).unwrap();
        assert_eq!((on.facts, on.holds()), (1, true), "{:?}", on.failed);
        // A state with the bowl beside the plate breaks it: that init, that fact.
        let beside = check(&mut env, &fixture::states(0.3), &task, &[0]).unwrap();
        assert_eq!(
            beside.failed,
            [Finding { init: 0, fact: "(on bowl_1 plate_1)".into(), detail: "LIBERO's predicate is false".into() }]
        );
        assert_ne!(digest([&on]), digest([&beside]));
        // A task whose own variation moves the bowl leaves that fact out instead.
        let moved = Task {
            variations: vec![EpisodeVariation::Position { object: "bowl_1".into(), dx: 0.3, dy: 0.0 }],
            ..task.clone()
        };
        let p = check(&mut env, &fixture::states(0.0), &moved, &[0]).unwrap();
        assert_eq!((p.facts, p.moved.len(), p.holds()), (0, 1, true));
        // So does a LIBERO-PRO 2.0 static case that moves the goal's object (S01) at reset.
        let s01 = crate::task::pro2::ours(crate::task::pro2::cases::case("S01").unwrap());
        let staged = Task { variations: s01.into_iter().map(EpisodeVariation::Perturbation).collect(), ..task.clone() };
        let p = check(&mut env, &fixture::states(0.0), &staged, &[0]).unwrap();
        assert_eq!((p.facts, p.moved.len(), p.holds()), (0, 1, true), "{:?}", p.failed);
    }
}
