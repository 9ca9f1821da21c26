//! The one episode runner: a run's (task, seed, episode) cells on the worker pool, a policy and
//! a scene slot per worker, each finished episode handed to a [`Sink`]: the run directory's
//! appender (`eval`), the dataset writer (`collect`), the oracle's frame keeper (`wm-eval`).
//! What watches an episode and what it leaves besides its result is an [`Episodes`].
//!
//! Written once here for all of them: policies built and connected before the first episode
//! (a server that is not there records nothing), the cells a shard holds, the cells a sink
//! already has skipped (resume), episodes the infrastructure failed told apart from the
//! policy's failures (not run, counted by kind), and `stop_on_error`. Each episode starts as
//! an evaluation's (task, seed, episode) starts ([`Start::for_eval`] with the run's episodes
//! per seed and robot-init mode), so `collect` and the oracle re-run what `eval` runs.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::Instant;

use libero_interface::{Needs, Policy, PolicyError, Preprocessing};

use crate::data::DataRoot;
use crate::error::{EpisodeError, ErrorKind};
use crate::observe::camera::Renderer;
use crate::results::grid::Grid;
use crate::results::{EpisodeResult, RunSpec};
use crate::run::episode::{self, Outcome, Protocol, Watcher};
use crate::run::scenes::{Parts, SceneCache, SceneKey, Slot};
use crate::run::start::{self, Start, Started};
use crate::sim::Env;
use crate::task::Task;

/// One cell of a run: episode `episode` of seed `seed` of `task`; `index` is its place in the
/// run's order ([`cells`]), so that a sink can put episodes back in that order.
#[derive(Debug, Clone, Copy)]
pub struct Cell<'t> {
    pub index: usize,
    pub task: &'t Task,
    pub seed: u64,
    pub episode: usize,
}

/// What watches each episode, and what it leaves besides its result line.
pub trait Episodes: Sync {
    /// The watcher of one episode (it may borrow the recording renderer).
    type Watch<'r>: Watcher;
    /// What a finished episode leaves (a recording, a file written, nothing).
    type Output: Send;
    /// The side of the recording renderer `cell` needs, if any.
    fn recording_size(&self, _cell: &Cell) -> Option<usize> {
        None
    }
    fn watch<'r>(
        &self,
        cell: &Cell,
        env: &Env,
        recording: Option<&'r mut Renderer>,
        started: &Started,
    ) -> Result<Self::Watch<'r>, EpisodeError>;
    /// After the episode: what it leaves. An error makes the episode not run (an internal one).
    fn finish(
        &self,
        cell: &Cell,
        watch: Self::Watch<'_>,
        started: &Started,
        outcome: &Outcome,
    ) -> Result<Self::Output, EpisodeError>;
}

/// An episode as the runner hands it to a sink: its result line and, when it ran to a verdict,
/// what it left.
pub struct Finished<'t, O> {
    pub cell: Cell<'t>,
    pub result: EpisodeResult,
    pub output: Option<O>,
}

/// Where finished episodes go.
pub trait Sink<O> {
    type Error: From<PolicyError>;
    /// Whether the sink already holds this cell (a resumed run skips it).
    fn has(&self, cell: &Cell) -> bool;
    /// Called once, before any episode runs, with the cells to run (in order) and the number
    /// of cells the sink already held.
    fn start(&mut self, _todo: &[Cell], _already: usize) {}
    /// Every episode, in the order they finish (see [`Cell::index`]). An error stops the run.
    fn accept(&mut self, finished: Finished<'_, O>) -> Result<(), Self::Error>;
    /// Whether the sink keeps episodes in run order (holding back those that finish early):
    /// workers then take cells in that order, all on one scene at a time, rather than each on
    /// a scene of its own ([`CellQueue`]).
    fn in_order(&self) -> bool {
        false
    }
}

/// How a run is carried out (none of it changes its results).
pub struct Runner<'a> {
    pub data: &'a DataRoot,
    pub spec: &'a RunSpec,
    pub jobs: usize,
    /// Stop at the first episode that could not be run, handing nothing of it to the sink; the
    /// episodes already finished stay where the sink put them.
    pub stop_on_error: bool,
}

/// A policy for worker `worker` (which may pick one of several servers).
pub type MakePolicy<'a> = dyn Fn(usize) -> Result<Box<dyn Policy>, PolicyError> + Sync + 'a;

/// What a run left undone.
#[derive(Debug, Default)]
pub struct Ran {
    /// Episodes not run, by kind (handed to the sink, which may record them).
    pub not_run: BTreeMap<ErrorKind, usize>,
    /// The first episode not run, when `stop_on_error` stopped the run there.
    pub stopped: Option<EpisodeResult>,
}

/// A run's cells in the order it runs them: the tasks with those of one scene next to each
/// other (in the order each scene first comes), so that a worker keeps its scene, environment
/// and renderers from one task to the next (LIBERO-Plus lists a base task's variants by
/// dimension, not by base task), then seeds, then episodes; only those of the spec's shard.
pub fn cells<'t>(tasks: &'t [Task], spec: &RunSpec) -> Vec<Cell<'t>> {
    let grid = Grid::new(spec);
    by_scene(tasks)
        .into_iter()
        .flat_map(|task| {
            spec.seeds
                .iter()
                .flat_map(move |&seed| (0..spec.episodes_per_task).map(move |episode| (task, seed, episode)))
        })
        .filter(|(task, seed, e)| grid.holds(&task.id, *seed, *e))
        .enumerate()
        .map(|(index, (task, seed, episode))| Cell { index, task, seed, episode })
        .collect()
}

fn by_scene(tasks: &[Task]) -> Vec<&Task> {
    let mut first: BTreeMap<SceneKey, usize> = BTreeMap::new();
    let mut ordered: Vec<(usize, usize, &Task)> = tasks
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let n = first.len();
            (*first.entry(SceneKey::of(t)).or_insert(n), i, t)
        })
        .collect();
    ordered.sort_by_key(|(scene, i, _)| (*scene, *i));
    ordered.into_iter().map(|(_, _, t)| t).collect()
}

/// Which cell a worker runs next. Apart (the default): the next cell of the scene the worker
/// is on; else the first cell of a scene no other worker is on; else the first cell left. So
/// workers compile different scenes at once rather than one waiting for the other's compile of
/// the same scene (half of the quick start's set-up was that wait), and two share a scene only
/// when no other is left. In order: the first cell left, whoever asks.
struct CellQueue<'t> {
    apart: bool,
    state: Mutex<Scenes<'t>>,
}

struct Scenes<'t> {
    /// The cells left, by scene, in the order scenes first come.
    groups: Vec<std::collections::VecDeque<Cell<'t>>>,
    /// The group each worker last took a cell of.
    on: Vec<Option<usize>>,
}

impl<'t> CellQueue<'t> {
    fn new(cells: Vec<Cell<'t>>, jobs: usize, apart: bool) -> Self {
        let mut index: BTreeMap<SceneKey, usize> = BTreeMap::new();
        let mut groups: Vec<std::collections::VecDeque<Cell>> = Vec::new();
        for cell in cells {
            let n = groups.len();
            let g = *index.entry(SceneKey::of(cell.task)).or_insert(n);
            if g == n {
                groups.push(Default::default());
            }
            groups[g].push_back(cell);
        }
        CellQueue { apart, state: Mutex::new(Scenes { groups, on: vec![None; jobs.max(1)] }) }
    }
}

impl<'t> crate::run::pool::Queue<Cell<'t>> for CellQueue<'t> {
    fn next(&self, worker: usize) -> Option<Cell<'t>> {
        let mut guard = self.state.lock().ok()?;
        let Scenes { groups, on } = &mut *guard;
        let left = |g: &usize| !groups[*g].is_empty();
        let first = (0..groups.len()).find(left)?;
        let g = if !self.apart {
            first
        } else if let Some(mine) = on[worker].filter(left) {
            mine
        } else {
            let taken = |g: &usize| on.iter().enumerate().any(|(w, o)| w != worker && *o == Some(*g));
            (0..groups.len()).find(|g| left(g) && !taken(g)).unwrap_or(first)
        };
        on[worker] = Some(g);
        groups[g].pop_front()
    }
}

/// What a worker keeps across episodes.
struct Worker {
    policy: Box<dyn Policy>,
    slot: Option<Slot>,
}

/// One policy per worker, built and connected, and what they need.
pub struct Policies {
    slots: Vec<Mutex<Option<Box<dyn Policy>>>>,
    pub needs: Needs,
    pub preprocessing: Preprocessing,
}

impl Runner<'_> {
    /// One policy per worker from `make_policy`, each connected before any episode runs, so a
    /// server that is not there stops the run with nothing recorded.
    pub fn connect(&self, make_policy: &MakePolicy) -> Result<Policies, PolicyError> {
        let mut slots = Vec::new();
        for worker in 0..self.jobs.max(1) {
            let mut p = make_policy(worker)?;
            p.connect()?;
            slots.push(Mutex::new(Some(p)));
        }
        let (needs, preprocessing) = {
            let first = slots[0].lock().unwrap();
            let p = first.as_ref().expect("just built");
            (p.needs(), p.preprocessing())
        };
        Ok(Policies { slots, needs, preprocessing })
    }

    /// Runs `cells` that `sink` does not hold yet, each watched by `episodes`.
    pub fn run<'t, E: Episodes, S: Sink<E::Output>>(
        &self,
        policies: Policies,
        cells: Vec<Cell<'t>>,
        episodes: &E,
        sink: &mut S,
    ) -> Result<Ran, S::Error> {
        let Policies { slots, needs, .. } = policies;
        let total = cells.len();
        // The scenes' offscreen buffers fit the largest image any cell draws.
        let recording = cells.iter().filter_map(|c| episodes.recording_size(c)).max().unwrap_or(0);
        let todo: Vec<Cell> = cells.into_iter().filter(|c| !sink.has(c)).collect();
        sink.start(&todo, total - todo.len());
        let offscreen =
            needs.image_size.max(recording).max(if needs.simulator { crate::run::sandbox::ORACLE_SIZE } else { 1 });
        let cache = SceneCache::new(self.data, offscreen);
        let mut ran = Ran::default();
        let stops = |f: &Finished<E::Output>| self.stop_on_error && !f.result.finished();
        let queue = CellQueue::new(todo, slots.len(), !sink.in_order());
        crate::run::pool::run_from(
            slots.len(),
            &queue,
            |worker| Worker {
                policy: slots[worker].lock().unwrap().take().expect("one policy per worker"),
                slot: None,
            },
            |w: &mut Worker, cell| {
                let (result, output) = self.episode(&cell, &cache, &mut w.slot, w.policy.as_mut(), &needs, episodes);
                Finished { cell, result, output }
            },
            stops,
            |finished| {
                if stops(&finished) {
                    ran.stopped.get_or_insert(finished.result);
                    return Ok(());
                }
                if let (false, Some(kind)) = (finished.result.finished(), finished.result.error_kind) {
                    *ran.not_run.entry(kind).or_default() += 1;
                }
                sink.accept(finished)
            },
        )?;
        Ok(ran)
    }

    /// One episode on a worker's slot: its result line, and what `episodes` made of it when it
    /// ran to a verdict.
    fn episode<E: Episodes>(
        &self,
        cell: &Cell,
        cache: &SceneCache,
        slot: &mut Option<Slot>,
        policy: &mut dyn Policy,
        needs: &Needs,
        episodes: &E,
    ) -> (EpisodeResult, Option<E::Output>) {
        let Cell { task, seed, episode: e, .. } = *cell;
        let failed = |init, error| (EpisodeResult::failed(&task.id, seed, e, init, error), None);
        if let Err(err) = cache.prepare(slot, task) {
            return failed(0, err);
        }
        let s = slot.as_mut().expect("slot was just prepared");
        let policy_size = (!needs.cameras.is_empty()).then_some(needs.image_size);
        let Parts { env, states, policy: renderer, recording, setup_seconds } =
            match s.parts(policy_size, episodes.recording_size(cell)) {
                Ok(p) => p,
                Err(err) => return failed(0, err),
            };
        // From here a failure still reports the set-up it came after, and the time it took (a
        // policy waited for at reset, a dead server's connect timeout).
        let t0 = Instant::now();
        let failed = |init, error| {
            let (r, o) = failed(init, error);
            (EpisodeResult { setup_seconds, seconds: t0.elapsed().as_secs_f64(), ..r }, o)
        };
        let how = Start {
            robot_init: self.spec.robot_init,
            ..Start::for_eval(task, seed, e, self.spec.episodes_per_task, states.rows, self.spec.replan)
        };
        let init = how.init;
        let started = match start::start(env, states, task, &how) {
            Ok(st) => st,
            Err(err) => return failed(init, (&err).into()),
        };
        if let Err(err) = policy.reset(&started.info, started.stream) {
            return failed(init, EpisodeError::policy("policy failed at reset", &err));
        }
        let mut watch = match episodes.watch(cell, env, recording, &started) {
            Ok(w) => w,
            Err(err) => return failed(init, err),
        };
        let protocol =
            Protocol { wait_steps: self.spec.wait_steps, replan: self.spec.replan, max_steps: task.max_steps };
        let out = episode::run(env, renderer, policy, needs, &started, &protocol, &mut watch);
        let (output, output_err) = match out.error.as_ref().filter(|e| !e.kind.is_policy_fault()) {
            // Not run: what it left is not kept.
            Some(_) => (None, None),
            None => match episodes.finish(cell, watch, &started, &out) {
                Ok(o) => (Some(o), None),
                Err(err) => (None, Some(err)),
            },
        };
        let error = out.error.or(output_err);
        let result = EpisodeResult {
            task: task.id.clone(),
            seed,
            episode: e,
            init_index: init,
            success: out.success,
            steps: out.steps,
            seconds: t0.elapsed().as_secs_f64(),
            setup_seconds,
            error_kind: error.as_ref().map(|e| e.kind),
            error: error.map(|e| e.message),
            track_error: out.tracks.map(|t| t.0),
            track_delta_avg: out.tracks.map(|t| t.1),
            decisions: out.decisions,
            server_seconds: out.server_seconds,
            perturbations: out.perturbations,
        };
        (result, output)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::suite::Registry;

    #[test]
    fn tasks_of_one_scene_run_next_to_each_other_in_the_order_scenes_first_come() {
        let base = Registry::builtin().task("libero_goal/turn_on_the_stove").unwrap();
        let task = |id: &str, bddl: &str, robot: &str| Task {
            id: id.into(),
            bddl: bddl.into(),
            embodiment: robot.into(),
            ..base.clone()
        };
        let tasks = [
            task("a1", "a.bddl", "panda"),
            task("b1", "b.bddl", "panda"),
            task("a2", "a.bddl", "panda"),
            task("a-ur5e", "a.bddl", "ur5e"),
            task("b2", "b.bddl", "panda"),
        ];
        let order: Vec<&str> = by_scene(&tasks).iter().map(|t| t.id.as_str()).collect();
        assert_eq!(order, ["a1", "a2", "b1", "b2", "a-ur5e"]);
    }

    #[test]
    fn workers_take_scenes_apart_and_share_one_only_when_none_is_left() {
        use crate::run::pool::Queue;
        let base = Registry::builtin().task("libero_goal/turn_on_the_stove").unwrap();
        let tasks: Vec<Task> = ["a", "b", "c"]
            .iter()
            .map(|b| Task { id: b.to_string(), bddl: format!("{b}.bddl").into(), ..base.clone() })
            .collect();
        // Scene a: 3 cells, b: 1, c: 2.
        let cell = |index, t: usize, episode| Cell { index, task: &tasks[t], seed: 0, episode };
        let cells = || vec![cell(0, 0, 0), cell(1, 0, 1), cell(2, 0, 2), cell(3, 1, 0), cell(4, 2, 0), cell(5, 2, 1)];
        let take = |q: &CellQueue, w| q.next(w).map(|c| (c.task.id.clone(), c.episode));
        let q = CellQueue::new(cells(), 2, true);
        let a = |e| Some(("a".to_string(), e));
        assert_eq!((take(&q, 0), take(&q, 1)), (a(0), Some(("b".into(), 0))), "worker 1 does not wait on a's compile");
        assert_eq!(take(&q, 0), a(1), "worker 0 stays on its scene");
        assert_eq!(take(&q, 1), Some(("c".into(), 0)), "b is done: the next scene nobody is on");
        assert_eq!((take(&q, 0), take(&q, 0)), (a(2), Some(("c".into(), 1))), "none left but c: shared");
        assert_eq!((take(&q, 0), take(&q, 1)), (None, None));
        // In order: the first cell left, whoever asks.
        let q = CellQueue::new(cells(), 2, false);
        let order: Vec<_> = (0..6).map(|i| take(&q, i % 2).unwrap()).collect();
        assert_eq!(
            order.iter().map(|(t, e)| format!("{t}{e}")).collect::<Vec<_>>(),
            ["a0", "a1", "a2", "b0", "c0", "c1"]
        );
    }
}
