//! `libero-integral`: list tasks, render scenes, run rollouts and measure simulation speed.

use std::collections::BTreeMap;
use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use clap::{Parser, Subcommand};
use libero_integral::assets::DataRoot;
use libero_integral::camera::{self, Renderer};
use libero_integral::env::{CompiledScene, Env};
use libero_integral::init_states::InitStates;
use libero_integral::predicates;
use libero_integral::suite::{self, Task};
use libero_interface::TaskInfo;
use rand::SeedableRng;
use serde_json::{Value, json};

type Error = Box<dyn std::error::Error>;

#[derive(Parser)]
#[command(name = "libero-integral", version, about = "LIBERO and LIBERO-INTEGRAL on MuJoCo, in Rust")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// How `render` and `rollout` start their episode.
#[derive(clap::Args, Clone)]
struct StartArgs {
    #[arg(long)]
    task: String,
    /// Init state index.
    #[arg(long, default_value_t = 0)]
    init: usize,
    #[arg(long)]
    embodiment: Option<String>,
    #[command(flatten)]
    variants: VariantArgs,
    /// Place objects with LIBERO's placement samplers (seeded by --seed) instead of loading a
    /// stored init state.
    #[arg(long)]
    sample_layout: bool,
    /// Episode seed (fixture placement, sampled layouts, policy noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// JSON {"objects": {name: {"pos": [x,y,z], "quat": [w,x,y,z]}}, "fixtures": {...}} applied
    /// after the init state: objects' free-joint poses (velocities zeroed), fixtures' body poses.
    #[arg(long)]
    set: Option<PathBuf>,
}

/// Which variations an episode of `render` or `rollout` gets.
#[derive(clap::Args, Clone)]
struct VariantArgs {
    /// Task suite to look the task up in (a built-in name or a suite file).
    #[arg(long)]
    suite: Option<String>,
    /// Which entry of the task's variant pool to use.
    #[arg(long, default_value_t = 0)]
    variant: usize,
    /// TOML file with `variations = [...]` applied on top of the task's own.
    #[arg(long)]
    variation: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// List tasks of a suite.
    Tasks {
        /// integral, libero_10, libero_goal, libero_object, libero_spatial, libero_90, libero, pro,
        /// all, or a suite file (.toml)
        #[arg(long, default_value = "integral")]
        suite: String,
        /// Put every task on this embodiment instead of the suite's.
        #[arg(long)]
        embodiment: Option<String>,
        /// Print a JSON array instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Render a task's init state from the agent-view and wrist cameras.
    Render {
        #[command(flatten)]
        start: StartArgs,
        /// Image width and height in pixels.
        #[arg(long, default_value_t = 256)]
        size: usize,
        #[arg(long)]
        out: PathBuf,
        /// Simplify render meshes to this error in millimetres (default 0: LIBERO's exact meshes,
        /// what policies see), to measure the speed–fidelity trade.
        #[arg(long, default_value_t = 0.0)]
        mesh_error: f32,
    },
    /// Run one episode (or N steps) and write a JSONL trace, one line per control step.
    Rollout {
        #[command(flatten)]
        start: StartArgs,
        /// scripted[:TEMPERATURE] (the privileged expert), zero, random[:SEED][:cameras], replay:FILE,
        /// openpi:ws://HOST:PORT[+ws://...][?prompt=libero&timeout=S&connect_timeout=S], or
        /// select:proposer=P,world_model=oracle|ws://...,critic=privileged|ws://...[,k=20][,horizon=5][,noise=1][,condition=tracks|actions]
        #[arg(long)]
        policy: String,
        /// Control steps to run (default: the task's step cap).
        #[arg(long)]
        steps: Option<u32>,
        /// Dummy actions before the policy starts (LIBERO evaluations wait 10).
        #[arg(long, default_value_t = 0)]
        wait: u32,
        /// Actions of each chunk executed before asking the policy again.
        #[arg(long, default_value_t = 5)]
        replan: usize,
        #[arg(long)]
        trace: PathBuf,
        /// Add ground-truth visual tracks to every line.
        #[arg(long)]
        tracks: bool,
        /// Also write an agentview video (GIF, 20 fps) with the tracks drawn on it.
        #[arg(long)]
        video: Option<PathBuf>,
        #[arg(long, default_value_t = 256)]
        size: usize,
    },
    /// Evaluate a policy on a suite: episodes × seeds per task, in parallel, resumable.
    Eval {
        #[arg(long, default_value = "integral")]
        suite: String,
        /// Only these task ids (comma-separated).
        #[arg(long, value_delimiter = ',')]
        tasks: Vec<String>,
        /// scripted[:TEMPERATURE] (the privileged expert), zero, random[:SEED][:cameras], replay:FILE,
        /// openpi:ws://HOST:PORT[+ws://...][?prompt=libero&timeout=S&connect_timeout=S], or
        /// select:proposer=P,world_model=oracle|ws://...,critic=privileged|ws://...[,k=20][,horizon=5][,noise=1][,condition=tracks|actions]
        #[arg(long)]
        policy: String,
        /// Episodes per task per seed (default: the suite's, else 10).
        #[arg(long)]
        episodes: Option<usize>,
        #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
        seeds: Vec<u64>,
        #[arg(long)]
        out: PathBuf,
        /// Parallel workers (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Continue an interrupted run in --out, skipping finished episodes.
        #[arg(long)]
        resume: bool,
        /// Dummy actions before the policy starts.
        #[arg(long, default_value_t = 10)]
        wait: u32,
        /// Actions of each chunk executed before asking the policy again.
        #[arg(long, default_value_t = 5)]
        replan: usize,
        /// Write agentview videos (GIF, with gripper tracks) of the first K episodes of the first
        /// seed of every task into DIR/videos/.
        #[arg(long, default_value_t = 0)]
        videos: usize,
        /// Also write every episode as DIR/episodes/TASK_sSEED_eEPISODE.npz: actions, robot state
        /// and ground-truth tracks after each step.
        #[arg(long)]
        export: bool,
        /// Put every task on this embodiment instead of the suite's.
        #[arg(long)]
        embodiment: Option<String>,
        /// Cap every task's policy steps at N (for smoke tests; the cap is part of the run).
        #[arg(long)]
        max_steps: Option<u32>,
        /// Stop the run at the first episode that ends in an error (a dead policy server)
        /// instead of recording it and going on; finished episodes stay on disk.
        #[arg(long)]
        stop_on_error: bool,
    },
    /// Rebuild summary.json, report.md and categories.svg of a run and print one format.
    Report {
        dir: PathBuf,
        /// md, csv, latex, svg or json
        #[arg(long, default_value = "md")]
        format: String,
    },
    /// Put several runs side by side (best per column marked), with paired comparisons against
    /// the first run where the task × seed × episode grids match.
    Compare {
        #[arg(required = true, num_args = 2..)]
        dirs: Vec<PathBuf>,
        /// md or latex
        #[arg(long, default_value = "md")]
        format: String,
        /// Also write a bar chart of success by category.
        #[arg(long)]
        svg: Option<PathBuf>,
        /// Row labels, one per run (comma-separated; default: each run's policy).
        #[arg(long, value_delimiter = ',')]
        names: Vec<String>,
    },
    /// Build every task of a suite: parse, assemble and compile its scene, load init state 0 and
    /// take one control step. Prints one line per task and fails if any task fails.
    Check {
        #[arg(long, default_value = "libero")]
        suite: String,
        /// Only tasks whose id contains this text.
        #[arg(long)]
        filter: Option<String>,
        #[arg(long)]
        embodiment: Option<String>,
        /// Tasks checked in parallel.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
    },
    /// Solve an embodiment's home arm pose so that its grip site starts where the Panda's does
    /// (position and orientation), and print it for the embodiment's spec file.
    Calibrate {
        #[arg(long)]
        embodiment: String,
        /// The scene to solve in (the pose relative to the robot base is the same in all).
        #[arg(long, default_value = "libero_goal/put_the_bowl_on_the_plate")]
        task: String,
    },
    /// Measure simulation throughput in control steps per second.
    Bench {
        #[arg(long, default_value = "libero_10/LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket")]
        task: String,
        #[arg(long, default_value_t = 200)]
        steps: u32,
        #[arg(long, default_value_t = 256)]
        size: usize,
        /// Comma-separated camera names, or `none` for physics only.
        #[arg(long, default_value = "agentview,wrist")]
        cameras: String,
        /// Parallel environments, one thread each.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        #[arg(long)]
        json: bool,
        /// Simplify render meshes to this error in millimetres (default 0: LIBERO's exact meshes,
        /// what policies see), to measure the speed–fidelity trade.
        #[arg(long, default_value_t = 0.0)]
        mesh_error: f32,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Tasks { suite, embodiment, json } => tasks(&suite, embodiment.as_deref(), json),
        Command::Render { start, size, out, mesh_error } => render(&start, size, &out, mesh_error),
        Command::Rollout { start, policy, steps, wait, replan, trace, tracks, video, size } => {
            rollout(&RolloutArgs { start, policy, steps, wait, replan, trace, tracks, video, size })
        }
        Command::Check { suite, filter, embodiment, jobs } => check(&suite, filter.as_deref(), embodiment.as_deref(), jobs),
        Command::Eval { suite, tasks, policy, episodes, seeds, out, jobs, resume, wait, replan, videos, export, embodiment, max_steps, stop_on_error } => {
            eval(&EvalArgs { suite, tasks, policy, episodes, seeds, out, jobs, resume, wait, replan, videos, export, embodiment, max_steps, stop_on_error })
        }
        Command::Report { dir, format } => report(&dir, &format),
        Command::Compare { dirs, format, svg, names } => compare(&dirs, &format, svg.as_deref(), &names),
        Command::Bench { task, steps, size, cameras, jobs, json, mesh_error } => bench(&BenchArgs { id: task, steps, size, cameras, jobs, json, mesh_error }),
        Command::Calibrate { embodiment, task } => calibrate(&embodiment, &task),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Looks a task up (in `suite`, or any built-in suite) and puts it on `embodiment` if given.
fn find_task(id: &str, suite: Option<&str>, embodiment: Option<&str>) -> Result<Task, Error> {
    let registry = suite::Registry::builtin();
    let task = match suite {
        Some(s) => registry.tasks(s)?.into_iter().find(|t| t.id == id).ok_or_else(|| format!("unknown task '{id}' in suite '{s}'"))?,
        None => registry.task(id)?,
    };
    let task = with_embodiment(task, embodiment);
    libero_integral::embodiment::EmbodimentSpec::builtin(&task.embodiment)?;
    Ok(task)
}

fn with_embodiment(task: Task, embodiment: Option<&str>) -> Task {
    match embodiment {
        Some(e) => Task { embodiment: e.to_string(), ..task },
        None => task,
    }
}

fn selected_tasks(selector: &str, embodiment: Option<&str>) -> Result<Vec<Task>, Error> {
    if let Some(e) = embodiment {
        libero_integral::embodiment::EmbodimentSpec::builtin(e)?;
    }
    Ok(suite::Registry::builtin().tasks(selector)?.into_iter().map(|t| with_embodiment(t, embodiment)).collect())
}

/// The variations of one episode: the task's own, its pool entry, then a file's.
fn episode_variations(task: &Task, args: &VariantArgs) -> Result<Vec<libero_integral::variation::Variation>, Error> {
    let mut v = task.variations.clone();
    if !task.pool.is_empty() {
        let entry = task.pool.get(args.variant).ok_or_else(|| format!("--variant {}: task '{}' has {} variants", args.variant, task.id, task.pool.len()))?;
        v.push(entry.clone());
    }
    if let Some(file) = &args.variation {
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct VariationFile {
            variations: Vec<libero_integral::variation::Variation>,
        }
        let text = fs::read_to_string(file).map_err(|e| format!("cannot read {}: {e}", file.display()))?;
        let parsed: VariationFile = toml::from_str(&text).map_err(|e| format!("{}: {}", file.display(), e.message()))?;
        v.extend(parsed.variations);
    }
    Ok(v)
}

fn tasks(selector: &str, embodiment: Option<&str>, as_json: bool) -> Result<(), Error> {
    let mut tasks = selected_tasks(selector, embodiment)?;
    let data = DataRoot::locate()?;
    for t in &mut tasks {
        let paraphrase = t.variations.iter().find_map(|v| v.instruction().map(str::to_string));
        t.language = match paraphrase {
            Some(p) => p,
            None => libero_integral::bddl::parse_file(&data.file(&t.bddl)?)?.language,
        };
    }
    if as_json {
        println!("{}", serde_json::to_string_pretty(&tasks)?);
    } else {
        let out = std::io::stdout();
        let mut out = out.lock();
        let width = tasks.iter().map(|t| t.id.len()).max().unwrap_or(2);
        writeln!(out, "{:<4} {:<10} {:<6} {:<10} {:<width$} language", "#", "category", "robot", "max_steps", "id")?;
        for (i, t) in tasks.iter().enumerate() {
            writeln!(out, "{:<4} {:<10} {:<6} {:<10} {:<width$} {}", i, t.category.as_deref().unwrap_or("-"), t.embodiment, t.max_steps, t.id, t.language)?;
        }
    }
    Ok(())
}

/// A task ready to simulate.
struct Loaded {
    task: Task,
    scene: Arc<CompiledScene>,
    states: InitStates,
}

fn load(task: Task, offscreen: usize, variations: &[libero_integral::variation::Variation]) -> Result<Loaded, Error> {
    let data = DataRoot::locate()?;
    let scene = CompiledScene::for_task(&data, &task.bddl, &task.embodiment, offscreen, variations)?;
    let states = InitStates::load(&data.file(&task.init_states)?)?;
    Ok(Loaded { task, scene: Arc::new(scene), states })
}

/// A task loaded and its environment reset as `start` asks, variations applied.
fn start_episode(start: &StartArgs, offscreen: usize) -> Result<(Loaded, Env, Vec<libero_integral::variation::Variation>), Error> {
    let task = find_task(&start.task, start.variants.suite.as_deref(), start.embodiment.as_deref())?;
    let variations = episode_variations(&task, &start.variants)?;
    let loaded = load(task, offscreen, &variations)?;
    let mut env = Env::new(loaded.scene.clone());
    let layout = variations.contains(&libero_integral::variation::Variation::Layout);
    if start.sample_layout || layout {
        env.reset_sampled(&mut episode_rng(start.seed))?;
    } else {
        env.reset_to_state(&loaded.states, start.init, &mut episode_rng(start.seed))?;
    }
    for v in &variations {
        v.apply(&mut env)?;
    }
    if let Some(path) = &start.set {
        apply_set_file(&mut env, path)?;
    }
    Ok((loaded, env, variations))
}

/// `--mesh-error` in metres, checked before anything is loaded.
fn mesh_error_m(mm: f32) -> Result<f32, Error> {
    if mm >= 0.0 && mm.is_finite() { Ok(mm / 1000.0) } else { Err(format!("--mesh-error must be a non-negative number of millimetres, not {mm}").into()) }
}

fn render(start: &StartArgs, size: usize, out: &Path, mesh_error_mm: f32) -> Result<(), Error> {
    let error_m = mesh_error_m(mesh_error_mm)?;
    let (_, mut env, _) = start_episode(start, size)?;
    let mut renderer = Renderer::with_mesh_error(&env, size, error_m)?;
    fs::create_dir_all(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    for name in camera::CAMERAS {
        let image = renderer.render(&mut env, name)?;
        let path = out.join(format!("{name}.png"));
        camera::write_png(&image, &path).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(())
}

fn episode_rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

struct RolloutArgs {
    start: StartArgs,
    policy: String,
    steps: Option<u32>,
    wait: u32,
    replan: usize,
    trace: PathBuf,
    tracks: bool,
    video: Option<PathBuf>,
    size: usize,
}

#[derive(serde::Deserialize)]
struct Pose {
    pos: [f64; 3],
    quat: [f64; 4],
}

/// The `--set` file: poses for named objects and fixtures.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SetFile {
    #[serde(default)]
    objects: BTreeMap<String, Pose>,
    #[serde(default)]
    fixtures: BTreeMap<String, Pose>,
}

fn apply_set_file(env: &mut Env, path: &Path) -> Result<(), Error> {
    let text = fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let set: SetFile = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    for (name, p) in &set.fixtures {
        env.place_fixture(name, p.pos, p.quat).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    for (name, p) in &set.objects {
        env.set_object_pose(name, p.pos, p.quat).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}

fn rollout(args: &RolloutArgs) -> Result<(), Error> {
    let mut policy = libero_world_models::from_spec(&args.policy, 0)?;
    let needs = policy.needs();
    let size = if needs.cameras.is_empty() { args.size } else { needs.image_size.max(args.size) };
    let (loaded, mut env, variations) = start_episode(&args.start, size)?;
    let scene = &loaded.scene;
    let info = TaskInfo {
        id: loaded.task.id.clone(),
        instruction: variations.iter().find_map(|v| v.instruction()).unwrap_or(&scene.scene.problem.language).to_string(),
        libero_language: loaded.task.libero_language(),
        embodiment: loaded.task.embodiment.clone(),
        max_steps: loaded.task.max_steps,
        replan: args.replan.max(1),
        cameras: camera::CAMERAS.iter().map(|c| c.to_string()).collect(),
    };
    policy.reset(&info, args.start.seed)?;
    let mut renderer = if needs.cameras.is_empty() { None } else { Some(Renderer::new(&env, needs.image_size)?) };

    let file = fs::File::create(&args.trace).map_err(|e| format!("cannot write {}: {e}", args.trace.display()))?;
    let mut out = BufWriter::new(file);
    let mut tracker = if args.tracks { Some(libero_integral::tracks::Tracker::new(&env, args.size)?) } else { None };
    let mut video = match &args.video {
        Some(path) => Some((libero_integral::video::Gif::create(path, args.size, args.size)?, Renderer::new(&env, args.size)?, libero_integral::video::Trail::default())),
        None => None,
    };
    let mut line0 = trace_line(&env, 0, None);
    let mut tracks0 = None;
    if let Some(t) = tracker.as_mut() {
        t.anchor_grid(&env)?;
        let tr = t.observe(&env)?;
        line0["tracks"] = serde_json::to_value(&tr)?;
        tracks0 = Some(tr);
    }
    if let Some((gif, r, trail)) = video.as_mut() {
        video_frame(&mut env, gif, r, trail, tracks0.as_ref())?;
    }
    let cams: BTreeMap<&str, camera::CameraInfo> =
        camera::CAMERAS.iter().map(|c| camera::camera_info(&env, c, args.size).map(|i| (*c, i))).collect::<Result<_, _>>()?;
    line0["cameras"] = serde_json::to_value(cams)?;
    writeln!(out, "{line0}")?;

    let protocol = libero_integral::episode::Protocol { wait_steps: args.wait, replan: args.replan, max_steps: args.steps.unwrap_or(loaded.task.max_steps) };
    let mut write_err = None;
    let outcome = libero_integral::episode::run(&mut env, renderer.as_mut(), policy.as_mut(), &needs, &info, &protocol, |e, step, action| {
        let mut line = trace_line(e, step, Some(action));
        let mut observed_tracks = None;
        if let Some(t) = tracker.as_mut() {
            let observed = t.observe(e).map_err(|err| err.to_string());
            match observed.as_ref().map(serde_json::to_value) {
                Ok(Ok(v)) => line["tracks"] = v,
                Ok(Err(err)) => {
                    write_err.get_or_insert(std::io::Error::other(err.to_string()));
                }
                Err(err) => {
                    write_err.get_or_insert(std::io::Error::other(err.clone()));
                }
            }
            observed_tracks = observed.ok();
            // The wrist grid starts afresh at every horizon, like a policy's chunk.
            if step % libero_integral::tracks::HORIZON == 0 {
                if let Err(err) = t.anchor_grid(e) {
                    write_err.get_or_insert(std::io::Error::other(err.to_string()));
                }
            }
        }
        if let Some((gif, r, trail)) = video.as_mut() {
            if let Err(err) = video_frame(e, gif, r, trail, observed_tracks.as_ref()) {
                write_err.get_or_insert(std::io::Error::other(err.to_string()));
            }
        }
        if let Err(err) = writeln!(out, "{line}") {
            write_err.get_or_insert(err);
        }
    });
    if let Some(err) = write_err {
        return Err(format!("cannot write {}: {err}", args.trace.display()).into());
    }
    if let Some(err) = outcome.error {
        out.flush()?;
        return Err(err.into());
    }
    out.flush()?;
    Ok(())
}

/// One agentview frame with the current tracks drawn, appended to the video.
fn video_frame(
    env: &mut Env,
    gif: &mut libero_integral::video::Gif,
    renderer: &mut Renderer,
    trail: &mut libero_integral::video::Trail,
    tracks: Option<&libero_integral::tracks::Tracks>,
) -> Result<(), Error> {
    gif.frame(&libero_integral::video::agentview_frame(env, renderer, trail, tracks)?)?;
    Ok(())
}

fn trace_line(env: &Env, step: u32, action: Option<&[f64; 7]>) -> Value {
    let cs = &env.compiled;
    let p = env.proprio();
    let data = env.data();
    let objects: serde_json::Map<String, Value> = cs
        .scene
        .objects
        .iter()
        .zip(&cs.index.objects)
        .filter(|(o, _)| !o.is_fixture)
        .map(|(o, ix)| (o.name.clone(), json!({"pos": data.xpos()[ix.body], "quat": data.xquat()[ix.body]})))
        .collect();
    let success = predicates::State { cs, data }.all(&cs.scene.problem.goal);
    json!({
        "step": step,
        "action": action,
        "eef_pos": p.eef_pos,
        "eef_quat": p.eef_quat,
        "joint_pos": p.joint_pos,
        "gripper_qpos": p.gripper_qpos,
        "objects": objects,
        "success": success,
    })
}

struct EvalArgs {
    suite: String,
    tasks: Vec<String>,
    policy: String,
    episodes: Option<usize>,
    seeds: Vec<u64>,
    out: PathBuf,
    jobs: Option<usize>,
    resume: bool,
    wait: u32,
    replan: usize,
    videos: usize,
    export: bool,
    embodiment: Option<String>,
    max_steps: Option<u32>,
    stop_on_error: bool,
}

/// An indicatif bar on stderr; indicatif hides it when stderr is not a terminal.
struct Bar(indicatif::ProgressBar, Instant);

impl libero_integral::eval::Progress for Bar {
    fn start(&mut self, total: usize, already_done: usize) {
        self.0.set_length(total as u64);
        self.0.set_position(already_done as u64);
        self.1 = Instant::now();
    }
    fn episode(&mut self, r: &libero_integral::episode::EpisodeResult, successes: usize, finished: usize) {
        let minutes = self.1.elapsed().as_secs_f64() / 60.0;
        let rate = (finished as f64 - self.0.position() as f64 + 1.0).max(1.0) / minutes.max(1e-9);
        self.0.inc(1);
        let task = r.task.rsplit('/').next().unwrap_or(&r.task);
        self.0.set_message(format!("success {successes}/{finished} | {rate:.1} episodes/min | {}", &task[..task.len().min(48)]));
    }
    fn finish(&mut self) {
        self.0.finish_and_clear();
    }
}

fn eval(args: &EvalArgs) -> Result<(), Error> {
    libero_world_models::from_spec(&args.policy, 0)?;
    let mut tasks: Vec<Task> = selected_tasks(&args.suite, args.embodiment.as_deref())?;
    if !args.tasks.is_empty() {
        for id in &args.tasks {
            if !tasks.iter().any(|t| &t.id == id) {
                return Err(format!("--tasks: '{id}' is not a task of suite '{}'", args.suite).into());
            }
        }
        tasks.retain(|t| args.tasks.contains(&t.id));
    }
    if let Some(cap) = args.max_steps {
        if cap == 0 {
            return Err("--max-steps must be at least 1".into());
        }
        for t in &mut tasks {
            t.max_steps = t.max_steps.min(cap);
        }
    }
    let episodes = args.episodes.or_else(|| tasks.iter().find_map(|t| t.episodes)).unwrap_or(10);
    if episodes == 0 || args.seeds.is_empty() {
        return Err("--episodes must be at least 1 and --seeds must name at least one seed".into());
    }
    if let Some(s) = args.seeds.iter().enumerate().find_map(|(i, s)| args.seeds[..i].contains(s).then_some(s)) {
        return Err(format!("--seeds: seed {s} is given twice").into());
    }
    let mut missing: BTreeMap<&str, usize> = BTreeMap::new();
    for t in &tasks {
        if libero_integral::embodiment::EmbodimentSpec::builtin(&t.embodiment).is_err() {
            *missing.entry(t.embodiment.as_str()).or_default() += 1;
        }
    }
    for (e, n) in &missing {
        eprintln!("warning: {n} task(s) need embodiment '{e}', which is not available yet; their episodes are recorded as errors");
    }
    let spec = libero_integral::eval::RunSpec {
        policy: args.policy.clone(),
        suite: args.suite.clone(),
        tasks: tasks
            .iter()
            .map(|t| libero_integral::eval::TaskEntry { id: t.id.clone(), category: t.category.clone(), embodiment: t.embodiment.clone(), max_steps: t.max_steps })
            .collect(),
        seeds: args.seeds.clone(),
        episodes_per_task: episodes,
        wait_steps: args.wait,
        replan: args.replan,
    };
    let data = DataRoot::locate()?;
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let bar = indicatif::ProgressBar::new(0).with_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} episodes | {msg}").expect("valid template").progress_chars("=> "),
    );
    let policy = args.policy.clone();
    let make = move |worker| libero_world_models::from_spec(&policy, worker);
    let options = libero_integral::eval::Options { jobs, resume: args.resume, videos: args.videos, export: args.export, stop_on_error: args.stop_on_error };
    libero_integral::eval::run(&data, &tasks, &spec, &args.out, &options, &make, &mut Bar(bar, Instant::now()))?;
    let summary = libero_integral::report::write(&args.out)?;
    print!("{}", libero_integral::report::comparison(std::slice::from_ref(&summary), false));
    eprintln!("wrote {}/episodes.jsonl, summary.json, report.md, categories.svg", args.out.display());
    Ok(())
}

fn report(dir: &Path, format: &str) -> Result<(), Error> {
    use libero_integral::report;
    if !["md", "csv", "latex", "svg", "json"].contains(&format) {
        return Err(format!("--format: unknown format '{format}' (md, csv, latex, svg, json)").into());
    }
    let s = report::write(dir)?;
    let text = match format {
        "md" => report::markdown(&s),
        "csv" => report::csv(&s),
        "latex" => report::comparison(std::slice::from_ref(&s), true),
        "svg" => report::svg_chart(std::slice::from_ref(&s)),
        _ => serde_json::to_string_pretty(&s)?,
    };
    print!("{text}");
    Ok(())
}

fn compare(dirs: &[PathBuf], format: &str, svg: Option<&Path>, names: &[String]) -> Result<(), Error> {
    use libero_integral::{eval, report, stats};
    if !["md", "latex"].contains(&format) {
        return Err(format!("--format: unknown format '{format}' (md, latex)").into());
    }
    if !names.is_empty() && names.len() != dirs.len() {
        return Err(format!("--names: {} names for {} runs", names.len(), dirs.len()).into());
    }
    let mut runs = Vec::new();
    let mut grids = Vec::new();
    for d in dirs {
        let spec = eval::read_run(d)?;
        let episodes = eval::read_episodes(d)?;
        grids.push((spec.tasks.iter().map(|t| t.id.clone()).collect::<Vec<_>>(), spec.seeds.clone(), spec.episodes_per_task, report::cells(&spec, &episodes)));
        let mut summary = report::summarize(&spec, &episodes);
        if let Some(name) = names.get(runs.len()) {
            summary.policy = name.clone();
        }
        runs.push(summary);
    }
    print!("{}", report::comparison(&runs, format == "latex"));
    let base = &grids[0];
    for (i, g) in grids.iter().enumerate().skip(1) {
        let same_shape = g.3.iter().flatten().map(Vec::len).eq(base.3.iter().flatten().map(Vec::len));
        if g.0 != base.0 || g.1 != base.1 || g.2 != base.2 || !same_shape {
            println!("
{} vs {}: different tasks, seeds or episodes; no paired comparison", runs[i].policy, runs[0].policy);
            continue;
        }
        let p = stats::paired(&g.3, &base.3, report::BOOTSTRAP_REPS, 0);
        println!(
            "
{} − {}: {:+.1} points, paired bootstrap 95% [{:+.1}, {:+.1}], probability of improvement {:.2}",
            runs[i].policy,
            runs[0].policy,
            100.0 * p.difference,
            100.0 * p.ci95[0],
            100.0 * p.ci95[1],
            p.probability_of_improvement
        );
    }
    if let Some(path) = svg {
        fs::write(path, report::svg_chart(&runs)).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
    Ok(())
}

fn calibrate(embodiment: &str, id: &str) -> Result<(), Error> {
    let home_pose = |e: &str| -> Result<(Env, [f64; 3], [f64; 9]), Error> {
        let loaded = load(find_task(id, None, Some(e))?, 64, &[])?;
        let mut env = Env::new(loaded.scene.clone());
        env.reset_to_state(&loaded.states, 0, &mut episode_rng(0))?;
        let home = env.scene().embodiment.arm.home_qpos.clone();
        env.set_arm_joints(&home);
        let (p, m) = env.grip_pose();
        Ok((env, p, m))
    };
    let (_, pos, mat) = home_pose("panda")?;
    let (mut env, _, _) = home_pose(embodiment)?;
    let start = env.scene().embodiment.arm.home_qpos.clone();
    let (q, e_pos, e_ori) = env.solve_arm_ik(pos, mat, &start);
    println!("home_qpos = [{}]", q.iter().map(|v| format!("{v:.6}")).collect::<Vec<_>>().join(", "));
    eprintln!("grip site {:.2e} m and {:.2e} rad from the Panda's home pose {pos:.4?}", e_pos, e_ori);
    Ok(())
}

fn check(selector: &str, filter: Option<&str>, embodiment: Option<&str>, jobs: usize) -> Result<(), Error> {
    let tasks: Vec<Task> = selected_tasks(selector, embodiment)?.into_iter().filter(|t| filter.is_none_or(|f| t.id.contains(f))).collect();
    if tasks.is_empty() {
        return Err(format!("no task of suite '{selector}' matches the filter").into());
    }
    DataRoot::locate()?;
    let total = tasks.len();
    let queue = Arc::new(std::sync::Mutex::new(tasks.into_iter().enumerate()));
    let failures = Arc::new(std::sync::Mutex::new(Vec::new()));
    let workers: Vec<_> = (0..jobs.max(1))
        .map(|_| {
            let (queue, failures) = (queue.clone(), failures.clone());
            std::thread::spawn(move || {
                loop {
                    let Some((i, task)) = queue.lock().unwrap().next() else { break };
                    let t0 = Instant::now();
                    let id = task.id.clone();
                    let outcome = (|| -> Result<(i32, i32), Error> {
                        let variations = task.variations.clone();
                        let loaded = load(task, 64, &variations)?;
                        let mut env = Env::new(loaded.scene.clone());
                        env.reset_to_state(&loaded.states, 0, &mut episode_rng(0))?;
                        env.step(&libero_policies::DUMMY, |_| {})?;
                        let f = loaded.scene.model.ffi();
                        Ok((f.nq, f.nbody))
                    })();
                    match outcome {
                        Ok((nq, nbody)) => println!("[{:>3}/{total}] ok    {id} (nq {nq}, {nbody} bodies, {:.1} s)", i + 1, t0.elapsed().as_secs_f64()),
                        Err(e) => {
                            println!("[{:>3}/{total}] FAIL  {id}: {e}", i + 1);
                            failures.lock().unwrap().push(id);
                        }
                    }
                }
            })
        })
        .collect();
    for w in workers {
        w.join().map_err(|_| "a check worker panicked")?;
    }
    let failures = failures.lock().unwrap();
    if failures.is_empty() {
        println!("all {total} tasks build and step");
        Ok(())
    } else {
        Err(format!("{} of {total} tasks failed: {}", failures.len(), failures.join(", ")).into())
    }
}

struct BenchArgs {
    id: String,
    steps: u32,
    size: usize,
    cameras: String,
    jobs: usize,
    json: bool,
    mesh_error: f32,
}

fn bench(args: &BenchArgs) -> Result<(), Error> {
    let BenchArgs { steps, size, jobs, json: as_json, .. } = *args;
    let (id, cameras) = (args.id.as_str(), args.cameras.as_str());
    let mesh_error = mesh_error_m(args.mesh_error)?;
    let cams: Vec<String> = if cameras == "none" { vec![] } else { cameras.split(',').map(str::to_string).collect() };
    for c in &cams {
        if !camera::CAMERAS.contains(&c.as_str()) {
            return Err(format!("--cameras: unknown camera '{c}' (cameras: agentview, wrist, or none)").into());
        }
    }
    if jobs == 0 {
        return Err("--jobs must be at least 1".into());
    }
    let t0 = Instant::now();
    let loaded = load(find_task(id, None, None)?, size, &[])?;
    let setup = t0.elapsed().as_secs_f64();
    let bench = libero_integral::bench::StepBench { cameras: cams.clone(), size, steps, jobs, mesh_error_m: mesh_error };
    let libero_integral::bench::StepRate { steps_per_second: rate, seconds: wall } = libero_integral::bench::steps_per_second(&loaded.scene, &Arc::new(loaded.states), &bench)?;
    if as_json {
        println!(
            "{}",
            json!({"task": id, "steps": steps, "cameras": cams, "size": size, "jobs": jobs, "steps_per_second": rate, "seconds": wall, "setup_seconds": setup})
        );
    } else {
        println!("{id}: {rate:.1} control steps/s ({jobs} job(s) × {steps} steps, cameras: {}, {size}²; setup {setup:.1} s)", if cams.is_empty() { "none".to_string() } else { cams.join(",") });
    }
    Ok(())
}
