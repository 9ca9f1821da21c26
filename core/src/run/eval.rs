//! `eval` on the episode runner ([`crate::run::runner`]): the run directory taken and checked
//! (lock, spec, fingerprint, resume), every episode's result line appended and synced before
//! the next is reported (so an interrupted run loses nothing and `--resume` skips what is
//! done), and what an episode writes besides it (a video, an `.npz` export).

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use libero_interface::PolicyError;

use crate::data::DataRoot;
use crate::error::{EpisodeError, ErrorKind};
use crate::observe::camera::Renderer;
use crate::results::fingerprint::Fingerprint;
use crate::results::records::{EpisodeResult, RunSpec};
use crate::results::run_dir::{Prepared, RunDir, RunDirError};
use crate::run::episode::{Outcome, Watcher};
use crate::run::export::EpisodeLog;
use crate::run::premises;
use crate::run::runner::{self, Cell, Episodes, Finished, Runner, Sink};
use crate::run::start::Started;
use crate::sim::Env;
use crate::task::Task;

pub use crate::run::runner::MakePolicy;

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error(
        "stopped: {task}, seed {seed}, episode {episode} could not be run: {message}; the finished episodes are in {dir}, continue with --resume"
    )]
    Stopped { task: String, seed: u64, episode: usize, message: String, dir: PathBuf },
}

/// Progress as the runner reports it.
pub trait Progress: Send {
    /// Something the user should know that does not stop the run.
    fn warn(&mut self, message: &str);
    /// What the run is doing before its first episode.
    fn note(&mut self, message: &str);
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

/// What a finished run leaves: the episodes that were not run, by kind (they are excluded from
/// success rates, and `--resume` runs them again).
#[derive(Debug, Default)]
pub struct RunOutcome {
    pub not_run: BTreeMap<ErrorKind, usize>,
}

/// Runs every missing episode of `spec` into `dir`, with one policy per worker from `make_policy`.
/// Every worker's policy is built and connected before the first episode, so a server that is
/// not there stops the run with nothing recorded.
pub fn run(
    data: &DataRoot,
    tasks: &[Task],
    spec: &RunSpec,
    dir: &Path,
    options: &Options,
    make_policy: &MakePolicy,
    progress: &mut dyn Progress,
) -> Result<RunOutcome, EvalError> {
    let run_dir = RunDir::new(dir);
    let _lock = run_dir.lock()?;
    let runner = Runner { data, spec, jobs: options.jobs.max(1), stop_on_error: options.stop_on_error };
    let policies = runner.connect(make_policy)?;
    let fingerprint = || {
        let mut fingerprint = Fingerprint::of(data, spec, &policies.needs, policies.preprocessing.clone());
        // Every shard checks every task's premises, so the shards of one run agree (`merge`).
        progress.note(&format!("checking the premises of {} tasks' init states (LIBERO's settling)", spec.tasks.len()));
        let premises = premises::of_run(data, tasks, &spec.seeds, spec.episodes_per_task, runner.jobs);
        fingerprint.premises_sha256 = premises::digest_of_run(&premises);
        let broken: Vec<String> = premises
            .iter()
            .filter_map(|(id, r)| match r {
                Ok(p) if !p.holds() => Some(format!("{id} ({} facts)", p.failed.len())),
                _ => None,
            })
            .collect();
        if !broken.is_empty() {
            progress.warn(&format!(
                "{} tasks start with a broken premise on some init state: {}; `check --premises --tasks ID` names them",
                broken.len(),
                broken.join(", ")
            ));
        }
        Some(fingerprint)
    };
    let Prepared { existing, torn, warnings } = run_dir.prepare(spec, fingerprint, options.resume)?;
    if torn {
        progress.warn(&format!(
            "{}: its last line was torn (a crash or a full disk mid-write); moved it to {}",
            dir.join(crate::results::run_dir::EPISODES_FILE).display(),
            crate::results::run_dir::TORN_FILE
        ));
    }
    for w in warnings {
        progress.warn(&format!("{}: resuming a run recorded by another build ({w})", dir.display()));
    }
    let outputs = Outputs {
        videos: if options.videos > 0 { Some(run_dir.subdir("videos")?) } else { None },
        first_videos: options.videos,
        first_seed: spec.seeds[0],
        export: if options.export { Some(run_dir.subdir("episodes")?) } else { None },
    };
    let mut sink = Appender {
        finished: existing.iter().filter(|r| r.finished()).map(|r| (r.task.clone(), r.seed, r.episode)).collect(),
        successes: existing.iter().filter(|r| r.success).count(),
        done: 0,
        appender: run_dir.appender()?,
        progress,
    };
    sink.done = sink.finished.len();
    let ran = runner.run(policies, runner::cells(tasks, spec), &outputs, &mut sink)?;
    sink.progress.finish();
    if let Some(r) = ran.stopped {
        return Err(EvalError::Stopped {
            task: r.task,
            seed: r.seed,
            episode: r.episode,
            message: r.error.unwrap_or_default(),
            dir: dir.to_path_buf(),
        });
    }
    let mut outcome = RunOutcome::default();
    for r in run_dir.records(spec)? {
        if let (false, Some(kind)) = (r.finished(), r.error_kind) {
            *outcome.not_run.entry(kind).or_default() += 1;
        }
    }
    Ok(outcome)
}

/// `episodes.jsonl` as the runner's sink: each episode appended and synced before it is
/// reported.
struct Appender<'p> {
    /// The cells recorded as finished when the run started (a resumed run skips them).
    finished: HashSet<(String, u64, usize)>,
    successes: usize,
    done: usize,
    appender: crate::results::run_dir::Appender,
    progress: &'p mut dyn Progress,
}

impl Sink<()> for Appender<'_> {
    type Error = EvalError;

    fn has(&self, cell: &Cell) -> bool {
        self.finished.contains(&(cell.task.id.clone(), cell.seed, cell.episode))
    }

    fn start(&mut self, todo: &[Cell], already: usize) {
        self.progress.start(todo.len() + already, already);
    }

    fn accept(&mut self, f: Finished<'_, ()>) -> Result<(), EvalError> {
        self.appender.append(&f.result)?;
        self.done += f.result.finished() as usize;
        self.successes += f.result.success as usize;
        self.progress.episode(&f.result, self.successes, self.done);
        Ok(())
    }
}

/// An episode's agentview video with its gripper tracks drawn.
struct Recorder<'r> {
    video: crate::observe::video::Recorder<'r>,
    tracker: crate::observe::tracks::Tracker,
}

const VIDEO_SIZE: usize = 256;

/// What an evaluation writes besides its result lines: videos of the first episodes of the
/// first seed, and every episode's `.npz` export.
struct Outputs {
    videos: Option<PathBuf>,
    first_videos: usize,
    first_seed: u64,
    export: Option<PathBuf>,
}

impl Outputs {
    fn name(cell: &Cell) -> String {
        format!("{}_s{}_e{}", cell.task.id.replace('/', "__"), cell.seed, cell.episode)
    }

    fn video(&self, cell: &Cell) -> Option<PathBuf> {
        self.videos
            .as_ref()
            .filter(|_| cell.seed == self.first_seed && cell.episode < self.first_videos)
            .map(|d| d.join(format!("{}.gif", Self::name(cell))))
    }
}

/// One episode's video and export, and the first error either met.
pub struct Watch<'r> {
    video: Option<Recorder<'r>>,
    log: Option<EpisodeLog>,
    error: Option<String>,
}

impl Watcher for Watch<'_> {
    fn step(&mut self, env: &mut Env, step: u32, action: &[f64; 7]) {
        if let Some(r) = self.video.as_mut() {
            let tracks = r.tracker.observe(env).map_err(|e| e.to_string());
            if let Err(err) = tracks.and_then(|t| r.video.frame(env, Some(&t)).map_err(|e| e.to_string())) {
                self.error.get_or_insert(err);
            }
        }
        if let Some(l) = self.log.as_mut()
            && let Err(err) = l.record(env, step, action)
        {
            self.error.get_or_insert(err.to_string());
        }
    }
}

impl Episodes for Outputs {
    type Watch<'r> = Watch<'r>;
    type Output = ();

    fn recording_size(&self, cell: &Cell) -> Option<usize> {
        self.video(cell).map(|_| VIDEO_SIZE)
    }

    fn watch<'r>(
        &self,
        cell: &Cell,
        env: &Env,
        recording: Option<&'r mut Renderer>,
        started: &Started,
    ) -> Result<Watch<'r>, EpisodeError> {
        let internal = |e: String| EpisodeError::new(ErrorKind::Internal, e);
        let video = match self.video(cell).zip(recording) {
            Some((path, r)) => Some(Recorder {
                video: crate::observe::video::Recorder::create(r, &path, started.agentview_noise)
                    .map_err(|e| internal(e.to_string()))?,
                tracker: crate::observe::tracks::Tracker::new(env, VIDEO_SIZE).map_err(|e| internal(e.to_string()))?,
            }),
            None => None,
        };
        let log = self
            .export
            .as_ref()
            .map(|_| EpisodeLog::new(env, crate::run::export::IMAGE_SIZE))
            .transpose()
            .map_err(|e| internal(e.to_string()))?;
        Ok(Watch { video, log, error: None })
    }

    fn finish(&self, cell: &Cell, watch: Watch<'_>, _started: &Started, outcome: &Outcome) -> Result<(), EpisodeError> {
        let mut error = watch.error;
        drop(watch.video);
        if let (Some(l), Some(dir)) = (watch.log, self.export.as_ref()) {
            let path = dir.join(format!("{}.npz", Self::name(cell)));
            if let Err(err) = l.write(&path, outcome.success) {
                error.get_or_insert(format!("cannot write {}: {err}", path.display()));
            }
        }
        error.map_or(Ok(()), |e| Err(EpisodeError::new(ErrorKind::Internal, e)))
    }
}
