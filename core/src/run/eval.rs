//! The evaluation runner: every (task, seed, episode) of a run on the worker pool, each worker
//! owning its MuJoCo data, renderers and policy, each scene compiled once and shared, and kept
//! with its renderers while a worker's next task has the same scene ([`crate::run::scenes`]). Finished episodes are appended to `episodes.jsonl` and flushed before
//! the next is reported, so an interrupted run loses nothing and `--resume` skips what is done.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use libero_interface::{Needs, Policy, PolicyError};

use crate::data::DataRoot;
use crate::error::{EpisodeError, ErrorKind};
use crate::observe::camera::Renderer;
use crate::run::scenes::{Parts, SceneCache, SceneKey, Slot};
use crate::results::fingerprint::Fingerprint;
use crate::results::grid::Grid;
use crate::results::run_dir::{EpisodeResult, Prepared, RunDir, RunDirError, RunSpec};
use crate::run::episode::{self, Protocol};
use crate::run::export::EpisodeLog;
use crate::run::start::{self, Start, Started};
use crate::sim::Env;
use crate::task::Task;

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error("stopped: {task}, seed {seed}, episode {episode} could not be run: {message}; the finished episodes are in {dir}, continue with --resume")]
    Stopped { task: String, seed: u64, episode: usize, message: String, dir: PathBuf },
}

/// Progress as the runner reports it.
pub trait Progress: Send {
    /// Something the user should know that does not stop the run.
    fn warn(&mut self, message: &str);
    fn start(&mut self, total: usize, already_done: usize);
    fn episode(&mut self, result: &EpisodeResult, successes: usize, finished: usize);
    fn finish(&mut self);
}

/// How a run is carried out (none of it changes its results).
#[derive(Debug, Clone)]
pub struct Options {
    pub jobs: usize,
    pub resume: bool,
    /// Videos of the first `videos` episodes of the first seed of every task.
    pub videos: usize,
    /// Every episode as an `.npz` (actions, robot state, tracks) in `DIR/episodes/`.
    pub export: bool,
    /// Stop at the first episode that could not be run (a dead policy server), recording
    /// nothing for it; the episodes already finished stay recorded.
    pub stop_on_error: bool,
}

/// A policy for evaluation worker `worker` (which may pick one of several servers).
pub type MakePolicy<'a> = dyn Fn(usize) -> Result<Box<dyn Policy>, PolicyError> + Sync + 'a;

/// What a worker keeps across episodes.
struct Worker {
    policy: Box<dyn Policy>,
    slot: Option<Slot>,
}

/// What a finished run leaves: the episodes that were not run, by kind (they are excluded from
/// success rates, and `--resume` runs them again).
#[derive(Debug, Default)]
pub struct RunOutcome {
    pub not_run: BTreeMap<ErrorKind, usize>,
}

/// Runs every missing episode of `spec` into `dir`, with one policy per worker from `make_policy`.
/// Every worker's policy is built and connected before the first episode, so a server that is
/// not there stops the run with nothing recorded.
pub fn run(data: &DataRoot, tasks: &[Task], spec: &RunSpec, dir: &Path, options: &Options, make_policy: &MakePolicy, progress: &mut dyn Progress) -> Result<RunOutcome, EvalError> {
    let run_dir = RunDir::new(dir);
    let _lock = run_dir.lock()?;
    let jobs = options.jobs.max(1);
    let mut policies = Vec::with_capacity(jobs);
    for worker in 0..jobs {
        let mut p = make_policy(worker)?;
        p.connect()?;
        policies.push(Mutex::new(Some(p)));
    }
    let (needs, preprocessing) = {
        let first = policies[0].lock().unwrap();
        let p = first.as_ref().expect("just built");
        (p.needs(), p.preprocessing())
    };
    let fingerprint = Fingerprint::of(data, spec, &needs, preprocessing);
    let Prepared { existing, torn, warnings } = run_dir.prepare(spec, Some(&fingerprint), options.resume)?;
    if torn {
        progress.warn(&format!("{}: its last line was torn (a crash or a full disk mid-write); moved it to {}", dir.join(crate::results::run_dir::EPISODES_FILE).display(), crate::results::run_dir::TORN_FILE));
    }
    for w in warnings {
        progress.warn(&format!("{}: resuming a run recorded by another build ({w})", dir.display()));
    }
    let video_dir = if options.videos > 0 { Some(run_dir.subdir("videos")?) } else { None };
    let export_dir = if options.export { Some(run_dir.subdir("episodes")?) } else { None };

    let finished: HashSet<(&str, u64, usize)> = existing.iter().filter(|r| r.finished()).map(|r| (r.task.as_str(), r.seed, r.episode)).collect();
    let grid = Grid::new(spec);
    let total = grid.len();
    let already = finished.len();
    progress.start(total, already);
    let mut successes = existing.iter().filter(|r| r.success).count();
    let mut done = already;
    // The grid (this shard's, for a shard) is walked lazily: nothing proportional to its size
    // is held but what is recorded.
    let work = by_scene(tasks)
        .into_iter()
        .flat_map(|task| spec.seeds.iter().flat_map(move |&seed| (0..spec.episodes_per_task).map(move |e| (task, seed, e))))
        .filter(|(task, seed, e)| grid.holds(&task.id, *seed, *e) && !finished.contains(&(task.id.as_str(), *seed, *e)));

    let offscreen = needs.image_size.max(if options.videos > 0 { VIDEO_SIZE } else { 1 }).max(if needs.simulator { crate::run::sandbox::ORACLE_SIZE } else { 1 });
    let cache = SceneCache::new(data, offscreen);
    let mut appender = run_dir.appender()?;
    let mut stopped = None;
    let stops = |r: &EpisodeResult| options.stop_on_error && !r.finished();
    crate::run::pool::run(
        jobs,
        work,
        |worker| Worker { policy: policies[worker].lock().unwrap().take().expect("one policy per worker"), slot: None },
        |w: &mut Worker, (task, seed, e)| {
            let name = format!("{}_s{seed}_e{e}", task.id.replace('/', "__"));
            let outputs = Outputs {
                video: video_dir.as_ref().filter(|_| seed == spec.seeds[0] && e < options.videos).map(|d| d.join(format!("{name}.gif"))),
                export: export_dir.as_ref().map(|d| d.join(format!("{name}.npz"))),
            };
            run_one(task, seed, e, spec, &cache, &mut w.slot, w.policy.as_mut(), &needs, &outputs)
        },
        stops,
        |result| -> Result<(), EvalError> {
            // With --stop-on-error the episode that was not run is not recorded: `--resume` runs it.
            if stops(&result) {
                if stopped.is_none() {
                    let message = result.error.clone().unwrap_or_default();
                    stopped = Some(EvalError::Stopped { task: result.task, seed: result.seed, episode: result.episode, message, dir: dir.to_path_buf() });
                }
                return Ok(());
            }
            appender.append(&result)?;
            if result.finished() {
                done += 1;
            }
            successes += result.success as usize;
            progress.episode(&result, successes, done);
            Ok(())
        },
    )?;
    progress.finish();
    if let Some(e) = stopped {
        return Err(e);
    }
    let mut outcome = RunOutcome::default();
    for r in run_dir.records(spec)? {
        if let (false, Some(kind)) = (r.finished(), r.error_kind) {
            *outcome.not_run.entry(kind).or_default() += 1;
        }
    }
    Ok(outcome)
}

/// The tasks with those of one scene next to each other (in the order each scene first comes),
/// so that a worker keeps its scene, environment and renderers from one task to the next
/// (LIBERO-Plus lists a base task's variants by dimension, not by base task). What a run
/// records does not depend on the order.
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

/// An episode's agentview video with its gripper tracks drawn.
struct Recorder<'r> {
    video: crate::observe::video::Recorder<'r>,
    tracker: crate::observe::tracks::Tracker,
}

const VIDEO_SIZE: usize = 256;

impl<'r> Recorder<'r> {
    fn new(env: &Env, renderer: &'r mut Renderer, path: &Path, started: &Started) -> Result<Self, String> {
        Ok(Recorder {
            video: crate::observe::video::Recorder::create(renderer, path, started.agentview_noise).map_err(|e| e.to_string())?,
            tracker: crate::observe::tracks::Tracker::new(env, VIDEO_SIZE).map_err(|e| e.to_string())?,
        })
    }

    fn frame(&mut self, env: &mut Env) -> Result<(), String> {
        let tracks = self.tracker.observe(env).map_err(|e| e.to_string())?;
        self.video.frame(env, Some(&tracks)).map_err(|e| e.to_string())
    }
}

/// Files an episode writes besides its result line.
struct Outputs {
    video: Option<PathBuf>,
    export: Option<PathBuf>,
}

#[allow(clippy::too_many_arguments)]
fn run_one(task: &Task, seed: u64, e: usize, spec: &RunSpec, cache: &SceneCache, slot: &mut Option<Slot>, policy: &mut dyn Policy, needs: &Needs, outputs: &Outputs) -> EpisodeResult {
    let failed = |init, error| EpisodeResult::failed(&task.id, seed, e, init, error);
    let internal = |e: String| EpisodeError::new(ErrorKind::Internal, e);
    if let Err(err) = cache.prepare(slot, task) {
        return failed(0, err);
    }
    let s = slot.as_mut().expect("slot was just prepared");
    let policy_size = (!needs.cameras.is_empty()).then_some(needs.image_size);
    let Parts { env, states, policy: renderer, recording, setup_seconds } = match s.parts(policy_size, outputs.video.as_ref().map(|_| VIDEO_SIZE)) {
        Ok(p) => p,
        Err(err) => return failed(0, err),
    };
    // From here a failure still reports the set-up it came after.
    let failed = |init, error| EpisodeResult { setup_seconds, ..failed(init, error) };
    let t0 = Instant::now();
    let how = Start { robot_init: spec.robot_init, ..Start::for_eval(task, seed, e, spec.episodes_per_task, states.rows, spec.replan) };
    let init = how.init;
    let started = match start::start(env, states, task, &how) {
        Ok(st) => st,
        Err(err) => return failed(init, (&err).into()),
    };
    if let Err(err) = policy.reset(&started.info, started.stream) {
        return failed(init, EpisodeError::policy("policy failed at reset", &err));
    }
    let protocol = Protocol { wait_steps: spec.wait_steps, replan: spec.replan, max_steps: task.max_steps };
    let mut recorder = match outputs.video.as_deref().zip(recording).map(|(path, r)| Recorder::new(env, r, path, &started)).transpose() {
        Ok(r) => r,
        Err(err) => return failed(init, internal(err)),
    };
    let mut log = match outputs.export.as_ref().map(|_| EpisodeLog::new(env, crate::run::export::IMAGE_SIZE)).transpose() {
        Ok(l) => l,
        Err(err) => return failed(init, internal(err.to_string())),
    };
    let mut output_err = None;
    let out = episode::run(env, renderer, policy, needs, &started, &protocol, episode::on_step(|env, step, action| {
        if let Some(r) = recorder.as_mut()
            && let Err(err) = r.frame(env)
        {
            output_err.get_or_insert(err);
        }
        if let Some(l) = log.as_mut()
            && let Err(err) = l.record(env, step, action)
        {
            output_err.get_or_insert(err.to_string());
        }
    }));
    if let (Some(l), Some(path)) = (log, outputs.export.as_ref())
        && let Err(err) = l.write(path, out.success)
    {
        output_err.get_or_insert(format!("cannot write {}: {err}", path.display()));
    }
    let error = out.error.or(output_err.map(internal));
    EpisodeResult {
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
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::suite::Registry;

    #[test]
    fn tasks_of_one_scene_run_next_to_each_other_in_the_order_scenes_first_come() {
        let base = Registry::builtin().task("libero_goal/turn_on_the_stove").unwrap();
        let task = |id: &str, bddl: &str, robot: &str| Task { id: id.into(), bddl: bddl.into(), embodiment: robot.into(), ..base.clone() };
        let tasks = [task("a1", "a.bddl", "panda"), task("b1", "b.bddl", "panda"), task("a2", "a.bddl", "panda"), task("a-ur5e", "a.bddl", "ur5e"), task("b2", "b.bddl", "panda")];
        let order: Vec<&str> = by_scene(&tasks).iter().map(|t| t.id.as_str()).collect();
        assert_eq!(order, ["a1", "a2", "b1", "b2", "a-ur5e"]);
    }
}
