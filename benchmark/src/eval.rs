//! The evaluation runner: every (task, seed, episode) of a run, in parallel workers that each own
//! their MuJoCo data and renderer, with each scene compiled once. Finished episodes are appended
//! to `episodes.jsonl` and flushed before the next is reported, so an interrupted run loses
//! nothing and `--resume` skips what is done.

use std::collections::{BTreeMap, HashSet};
use std::fs::{self, File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock, Weak, mpsc};
use std::time::Instant;

use libero_interface::{Policy, PolicyError, TaskInfo};
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::assets::DataRoot;
use crate::camera::Renderer;
use crate::env::{CompiledScene, Env};
use crate::episode::{self, EpisodeResult, Protocol};
use crate::export::EpisodeLog;
use crate::init_states::InitStates;
use crate::suite::Task;

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{path}: {detail}")]
    Io { path: PathBuf, detail: String },
    #[error("{0} already holds results of another run ({1}); use another --out")]
    Mismatch(PathBuf, String),
    #[error("{0} already holds results; pass --resume to continue that run, or use another --out")]
    Exists(PathBuf),
    #[error("{path}:{line}: not an episode record: {detail}")]
    Corrupt { path: PathBuf, line: usize, detail: String },
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error("stopped after an episode failed ({task}, seed {seed}, episode {episode}): {message}; the finished episodes are in {dir}, continue with --resume")]
    Stopped { task: String, seed: u64, episode: usize, message: String, dir: PathBuf },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> EvalError + '_ {
    move |e| EvalError::Io { path: path.to_path_buf(), detail: e.to_string() }
}

/// What identifies a run; stored in `run.json` so `--resume` continues the same run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    pub policy: String,
    pub suite: String,
    pub tasks: Vec<TaskEntry>,
    pub seeds: Vec<u64>,
    pub episodes_per_task: usize,
    pub wait_steps: u32,
    pub replan: usize,
}

/// A task of a run, with what the report needs to know about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskEntry {
    pub id: String,
    pub category: Option<String>,
    pub embodiment: String,
    pub max_steps: u32,
}

pub const EPISODES_FILE: &str = "episodes.jsonl";
pub const RUN_FILE: &str = "run.json";

pub fn read_run(dir: &Path) -> Result<RunSpec, EvalError> {
    let path = dir.join(RUN_FILE);
    let text = fs::read_to_string(&path).map_err(io(&path))?;
    serde_json::from_str(&text).map_err(|e| EvalError::Io { path, detail: e.to_string() })
}

/// Every finished episode recorded in `dir`; a torn last line (a crash mid-write) is ignored.
pub fn read_episodes(dir: &Path) -> Result<Vec<EpisodeResult>, EvalError> {
    let path = dir.join(EPISODES_FILE);
    let file = match File::open(&path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
        Err(e) => return Err(io(&path)(e)),
    };
    let lines: Vec<String> = BufReader::new(file).lines().collect::<Result<_, _>>().map_err(io(&path))?;
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str(line) {
            Ok(r) => out.push(r),
            Err(_) if i + 1 == lines.len() => {}
            Err(e) => return Err(EvalError::Corrupt { path: path.clone(), line: i + 1, detail: e.to_string() }),
        }
    }
    Ok(out)
}

/// Progress as the runner reports it.
pub trait Progress: Send {
    fn start(&mut self, total: usize, already_done: usize);
    fn episode(&mut self, result: &EpisodeResult, successes: usize, finished: usize);
    fn finish(&mut self);
}

/// A worker's environment for its current task.
struct Slot {
    task: String,
    env: Env,
    renderer: Option<Renderer>,
    states: Arc<InitStates>,
    /// Keeps the task's compiled scene in the shared cache while this worker is on it.
    _scene: Arc<OnceLock<Loaded>>,
}

type Loaded = Result<(Arc<CompiledScene>, Arc<InitStates>), String>;

/// How a run is carried out (none of it changes its results).
#[derive(Debug, Clone)]
pub struct Options {
    pub jobs: usize,
    pub resume: bool,
    /// Videos of the first `videos` episodes of the first seed of every task.
    pub videos: usize,
    /// Every episode as an `.npz` (actions, robot state, tracks) in `DIR/episodes/`.
    pub export: bool,
    /// Stop handing out episodes after the first one that ends in an error (a dead policy
    /// server); the episodes already finished stay recorded.
    pub stop_on_error: bool,
}

/// Runs every missing episode of `spec` into `dir`. `make_policy(worker)` builds one policy per
/// worker.
pub fn run(
    data: &DataRoot,
    tasks: &[Task],
    spec: &RunSpec,
    dir: &Path,
    options: &Options,
    make_policy: &(dyn Fn(usize) -> Result<Box<dyn Policy>, PolicyError> + Sync),
    progress: &mut dyn Progress,
) -> Result<(), EvalError> {
    fs::create_dir_all(dir).map_err(io(dir))?;
    let existing = prepare(dir, spec, options.resume)?;
    let done: HashSet<(String, u64, usize)> = existing.iter().map(|r| (r.task.clone(), r.seed, r.episode)).collect();
    let video_dir = dir.join("videos");
    if options.videos > 0 {
        fs::create_dir_all(&video_dir).map_err(io(&video_dir))?;
    }
    let export_dir = dir.join("episodes");
    let needs = make_policy(0)?.needs();

    let mut work = Vec::new();
    for task in tasks {
        for &seed in &spec.seeds {
            for e in 0..spec.episodes_per_task {
                if !done.contains(&(task.id.clone(), seed, e)) {
                    work.push((task.clone(), seed, e));
                }
            }
        }
    }
    let total = tasks.len() * spec.seeds.len() * spec.episodes_per_task;
    progress.start(total, total - work.len());
    let mut successes = existing.iter().filter(|r| r.success).count();
    let mut finished = total - work.len();

    let queue = Mutex::new(work.into_iter());
    // Workers on the same task share one compiled scene; the cache holds it only as long as a
    // worker does, so a run over many tasks keeps no more scenes than it has workers.
    let scenes: Mutex<BTreeMap<String, Weak<OnceLock<Loaded>>>> = Mutex::new(BTreeMap::new());
    let size = needs.image_size.max(if options.videos > 0 { VIDEO_SIZE } else { 1 });
    let load = |task: &Task| -> Arc<OnceLock<Loaded>> {
        let cell = {
            let mut scenes = scenes.lock().unwrap();
            scenes.retain(|_, w| w.strong_count() > 0);
            match scenes.get(&task.id).and_then(Weak::upgrade) {
                Some(cell) => cell,
                None => {
                    let cell = Arc::new(OnceLock::new());
                    scenes.insert(task.id.clone(), Arc::downgrade(&cell));
                    cell
                }
            }
        };
        cell.get_or_init(|| {
            let scene = CompiledScene::for_task(data, &task.bddl, &task.embodiment, size, &task.variations).map_err(|e| e.to_string())?;
            let states = InitStates::load(&data.file(&task.init_states).map_err(|e| e.to_string())?).map_err(|e| e.to_string())?;
            Ok((Arc::new(scene), Arc::new(states)))
        });
        cell
    };

    let path = dir.join(EPISODES_FILE);
    let mut file = OpenOptions::new().create(true).append(true).open(&path).map_err(io(&path))?;
    let (tx, rx) = mpsc::channel::<EpisodeResult>();
    let stop = AtomicBool::new(false);
    let mut stopped = None;
    std::thread::scope(|scope| -> Result<(), EvalError> {
        for worker in 0..options.jobs.max(1) {
            let tx = tx.clone();
            let (queue, load, needs, stop) = (&queue, &load, &needs, &stop);
            let (video_dir, export_dir) = (&video_dir, &export_dir);
            scope.spawn(move || {
                let mut policy = make_policy(worker);
                let mut slot: Option<Slot> = None;
                loop {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let Some((task, seed, e)) = queue.lock().unwrap().next() else { break };
                    let name = format!("{}_s{seed}_e{e}", task.id.replace('/', "__"));
                    let video = (seed == spec.seeds[0] && e < options.videos).then(|| video_dir.join(format!("{name}.gif")));
                    let export = options.export.then(|| export_dir.join(format!("{name}.npz")));
                    let outputs = Outputs { video: video.as_deref(), export: export.as_deref() };
                    let result = match policy.as_mut() {
                        Ok(p) => run_one(&task, seed, e, spec, load, &mut slot, p.as_mut(), needs, outputs),
                        Err(err) => failed(&task, seed, e, 0, format!("cannot create the policy: {err}")),
                    };
                    // Set here, not when the result is written, so no worker starts another episode.
                    if options.stop_on_error && result.error.is_some() {
                        stop.store(true, Ordering::Relaxed);
                    }
                    if tx.send(result).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for result in rx {
            let line = serde_json::to_string(&result).expect("episode results serialize");
            writeln!(file, "{line}").and_then(|_| file.flush()).map_err(io(&path))?;
            finished += 1;
            successes += result.success as usize;
            progress.episode(&result, successes, finished);
            if let (true, None, Some(message)) = (options.stop_on_error, &stopped, &result.error) {
                stopped = Some(EvalError::Stopped { task: result.task.clone(), seed: result.seed, episode: result.episode, message: message.clone(), dir: dir.to_path_buf() });
            }
        }
        Ok(())
    })?;
    progress.finish();
    stopped.map_or(Ok(()), Err)
}

/// Checks `dir` against the run and returns the episodes already done.
fn prepare(dir: &Path, spec: &RunSpec, resume: bool) -> Result<Vec<EpisodeResult>, EvalError> {
    let run_path = dir.join(RUN_FILE);
    let existing = read_episodes(dir)?;
    if run_path.exists() {
        let old = read_run(dir)?;
        if &old != spec {
            return Err(EvalError::Mismatch(dir.to_path_buf(), format!("policy {}, suite {}, seeds {:?}, {} episodes", old.policy, old.suite, old.seeds, old.episodes_per_task)));
        }
        if !existing.is_empty() && !resume {
            return Err(EvalError::Exists(dir.to_path_buf()));
        }
    } else if !existing.is_empty() {
        return Err(EvalError::Exists(dir.to_path_buf()));
    }
    let text = serde_json::to_string_pretty(spec).expect("run spec serializes");
    fs::write(&run_path, text).map_err(io(&run_path))?;
    Ok(existing)
}

/// An episode's agentview video with its gripper tracks drawn.
struct Recorder {
    gif: crate::video::Gif,
    renderer: Renderer,
    tracker: crate::tracks::Tracker,
    trail: crate::video::Trail,
}

const VIDEO_SIZE: usize = 256;

impl Recorder {
    fn new(env: &Env, path: &Path) -> Result<Self, String> {
        Ok(Recorder {
            gif: crate::video::Gif::create(path, VIDEO_SIZE, VIDEO_SIZE).map_err(|e| e.to_string())?,
            renderer: Renderer::new(env, VIDEO_SIZE).map_err(|e| e.to_string())?,
            tracker: crate::tracks::Tracker::new(env, VIDEO_SIZE).map_err(|e| e.to_string())?,
            trail: crate::video::Trail::default(),
        })
    }

    fn frame(&mut self, env: &mut Env) -> Result<(), String> {
        let tracks = self.tracker.observe(env).map_err(|e| e.to_string())?;
        let img = crate::video::agentview_frame(env, &mut self.renderer, &mut self.trail, Some(&tracks)).map_err(|e| e.to_string())?;
        self.gif.frame(&img).map_err(|e| e.to_string())
    }
}

fn failed(task: &Task, seed: u64, episode: usize, init_index: usize, error: String) -> EpisodeResult {
    EpisodeResult { task: task.id.clone(), seed, episode, init_index, success: false, steps: 0, seconds: 0.0, error: Some(error), track_error: None, track_delta_avg: None, decisions: vec![] }
}

/// Files an episode writes besides its result line.
#[derive(Clone, Copy)]
struct Outputs<'a> {
    video: Option<&'a Path>,
    export: Option<&'a Path>,
}

#[allow(clippy::too_many_arguments)]
fn run_one(
    task: &Task,
    seed: u64,
    e: usize,
    spec: &RunSpec,
    load: &dyn Fn(&Task) -> Arc<OnceLock<Loaded>>,
    slot: &mut Option<Slot>,
    policy: &mut dyn Policy,
    needs: &libero_interface::Needs,
    outputs: Outputs,
) -> EpisodeResult {
    let t0 = Instant::now();
    if slot.as_ref().is_none_or(|s| s.task != task.id) {
        *slot = None;
        let cell = load(task);
        let (scene, states) = match cell.get().expect("load initializes the cell") {
            Ok(l) => l.clone(),
            Err(err) => return failed(task, seed, e, 0, format!("cannot load the task: {err}")),
        };
        let env = Env::new(scene);
        let renderer = if needs.cameras.is_empty() {
            None
        } else {
            match Renderer::new(&env, needs.image_size) {
                Ok(r) => Some(r),
                Err(err) => return failed(task, seed, e, 0, err.to_string()),
            }
        };
        *slot = Some(Slot { task: task.id.clone(), env, renderer, states, _scene: cell });
    }
    let s = slot.as_mut().expect("slot was just filled");
    let init = episode::init_index(seed, e, spec.episodes_per_task, s.states.rows);
    let stream = episode::episode_seed(&task.id, seed, e);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(stream);
    let mut variations = task.variations.clone();
    if !task.pool.is_empty() {
        variations.push(task.pool[episode::init_index(seed, e, spec.episodes_per_task, task.pool.len())].clone());
    }
    let started = if variations.contains(&crate::variation::Variation::Layout) {
        s.env.reset_sampled(&mut rng)
    } else {
        s.env.reset_to_state(&s.states, init, &mut rng)
    };
    if let Err(err) = started {
        return failed(task, seed, e, init, err.to_string());
    }
    for v in &variations {
        if let Err(err) = v.apply(&mut s.env) {
            return failed(task, seed, e, init, err.to_string());
        }
    }
    let info = TaskInfo {
        id: task.id.clone(),
        instruction: variations.iter().find_map(|v| v.instruction()).unwrap_or(&s.env.scene().problem.language).to_string(),
        libero_language: task.libero_language(),
        embodiment: task.embodiment.clone(),
        max_steps: task.max_steps,
        replan: spec.replan.max(1),
        cameras: crate::camera::CAMERAS.iter().map(|c| c.to_string()).collect(),
    };
    if let Err(err) = policy.reset(&info, stream) {
        return failed(task, seed, e, init, format!("policy failed at reset: {err}"));
    }
    let protocol = Protocol { wait_steps: spec.wait_steps, replan: spec.replan, max_steps: task.max_steps };
    let mut recorder = match outputs.video.map(|path| Recorder::new(&s.env, path)).transpose() {
        Ok(r) => r,
        Err(err) => return failed(task, seed, e, init, err),
    };
    let mut log = match outputs.export.map(|_| EpisodeLog::new(&s.env, crate::export::IMAGE_SIZE)).transpose() {
        Ok(l) => l,
        Err(err) => return failed(task, seed, e, init, err.to_string()),
    };
    let mut output_err = None;
    let out = episode::run(&mut s.env, s.renderer.as_mut(), policy, needs, &info, &protocol, |env, step, action| {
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
    });
    if let (Some(l), Some(path)) = (log, outputs.export)
        && let Err(err) = l.write(path, out.success)
    {
        output_err.get_or_insert(format!("cannot write {}: {err}", path.display()));
    }
    let error = out.error.or(output_err);
    EpisodeResult {
        task: task.id.clone(),
        seed,
        episode: e,
        init_index: init,
        success: out.success,
        steps: out.steps,
        seconds: t0.elapsed().as_secs_f64(),
        error,
        track_error: out.tracks.map(|t| t.0),
        track_delta_avg: out.tracks.map(|t| t.1),
        decisions: out.decisions,
    }
}
