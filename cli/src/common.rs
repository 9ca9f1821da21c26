//! What several commands share: finding tasks, and starting the one episode of `render` and
//! `rollout` through the library's episode start.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use libero_core::data::DataRoot;
use libero_core::observe::Drawing;
use libero_core::run::{Start, Started};
use libero_core::scene::EmbodimentSpec;
use libero_core::sim::{CompiledScene, Env, InitStates};
use libero_core::task::select::select;
use libero_core::task::{Registry, Task, Variation};

use crate::error::{CliError, Result};

/// How `render` and `rollout` start their episode.
#[derive(clap::Args, Clone)]
pub struct StartArgs {
    #[arg(long)]
    pub task: String,
    /// Init state index.
    #[arg(long, default_value_t = 0)]
    pub init: usize,
    #[arg(long)]
    pub embodiment: Option<String>,
    /// Task suite to look the task up in (a built-in name or a suite file).
    #[arg(long)]
    pub suite: Option<String>,
    /// Which entry of the task's variant pool to use.
    #[arg(long, default_value_t = 0)]
    pub variant: usize,
    /// TOML file with `variations = [...]` applied on top of the task's own.
    #[arg(long)]
    pub variation: Option<PathBuf>,
    /// Place objects with LIBERO's placement samplers (seeded by --seed) instead of loading a
    /// stored init state.
    #[arg(long)]
    pub sample_layout: bool,
    /// Episode seed (fixture placement, sampled layouts, sensor noise, policy noise).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Start LIBERO-Plus robot-init tasks with the arm at the perturbed joints (perturbed), or as
    /// LIBERO-Plus's evaluation runs them (as-libero-plus-runs: the stored arm, the perturbed
    /// posture target only).
    #[arg(long, value_enum, default_value = "perturbed")]
    pub robot_init: RobotInitArg,
    /// JSON {"objects": {name: {"pos": [x,y,z], "quat": [w,x,y,z]}}, "fixtures": {...}} applied
    /// after the init state: objects' free-joint poses (velocities zeroed), fixtures' body poses.
    #[arg(long)]
    pub set: Option<PathBuf>,
}

/// The task registry, with LIBERO-Plus's tasks read from the data root.
pub fn registry() -> Result<Registry> {
    Ok(Registry::with_data(DataRoot::locate()?.root()))
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum RobotInitArg {
    Perturbed,
    AsLiberoPlusRuns,
}

impl From<RobotInitArg> for libero_core::task::variation::RobotInitMode {
    fn from(a: RobotInitArg) -> Self {
        match a {
            RobotInitArg::Perturbed => Self::Perturbed,
            RobotInitArg::AsLiberoPlusRuns => Self::AsLiberoPlusRuns,
        }
    }
}

/// Looks a task up (in `suite`, or any built-in suite) and puts it on `embodiment` if given.
pub fn find_task(id: &str, suite: Option<&str>, embodiment: Option<&str>) -> Result<Task> {
    let task = with_embodiment(libero_core::task::select::find(&registry()?, id, suite)?, embodiment);
    EmbodimentSpec::builtin(&task.embodiment)?;
    Ok(task)
}

fn with_embodiment(task: Task, embodiment: Option<&str>) -> Task {
    match embodiment {
        Some(e) => Task { embodiment: e.to_string(), ..task },
        None => task,
    }
}

/// A stratified sample of a suite's tasks.
#[derive(clap::Args, Clone, Default)]
pub struct SampleArgs {
    /// Only N tasks, drawn stratified by base suite × dimension × level (the same N tasks for
    /// the same --sample-seed).
    #[arg(long, value_name = "N")]
    pub sample: Option<usize>,
    #[arg(long, default_value_t = 0, value_name = "S")]
    pub sample_seed: u64,
}

/// `--tasks`: keeps the tasks named, each of which must be one of `suite`'s.
pub fn only_tasks(tasks: &mut Vec<Task>, ids: &[String], suite: &str) -> Result<()> {
    if ids.is_empty() {
        return Ok(());
    }
    if let Some(id) = ids.iter().find(|id| !tasks.iter().any(|t| &t.id == *id)) {
        return Err(CliError::usage(format!("--tasks: '{id}' is not a task of suite '{suite}'")));
    }
    tasks.retain(|t| ids.contains(&t.id));
    Ok(())
}

/// `--max-steps N`: caps every task's policy steps at N (at least 1).
pub fn cap_steps(tasks: &mut [Task], cap: Option<u32>) -> Result<()> {
    let Some(cap) = cap else { return Ok(()) };
    if cap == 0 {
        return Err(CliError::usage("--max-steps must be at least 1"));
    }
    for t in tasks {
        t.max_steps = t.max_steps.min(cap);
    }
    Ok(())
}

/// The tasks of a suite selector (`SUITE` or `SUITE:FILTER,...`), sampled if asked, on
/// `embodiment` if given.
pub fn selected_tasks(selector: &str, sample: &SampleArgs, embodiment: Option<&str>) -> Result<Vec<Task>> {
    if let Some(e) = embodiment {
        EmbodimentSpec::builtin(e)?;
    }
    // `available` needs the data root, which the core's selector does not look at.
    let words: Vec<&str> = selector.split_once(':').map(|(_, f)| f.split(',').collect()).unwrap_or_default();
    let only_available = words.contains(&"available");
    let selector = match selector.split_once(':') {
        Some((suite, _)) if only_available => {
            let rest: Vec<&str> = words.into_iter().filter(|w| *w != "available").collect();
            if rest.is_empty() { suite.to_string() } else { format!("{suite}:{}", rest.join(",")) }
        }
        _ => selector.to_string(),
    };
    let mut tasks = select(&registry()?, &selector)?;
    if only_available {
        let data = DataRoot::locate()?;
        let mut availability = libero_core::run::availability::Availability::new(&data);
        tasks.retain(|t| availability.missing(t).is_empty());
    }
    if let Some(n) = sample.sample {
        tasks = libero_core::task::select::sample(tasks, n, sample.sample_seed)?;
    }
    Ok(tasks.into_iter().map(|t| with_embodiment(t, embodiment)).collect())
}

/// A task loaded: its compiled scene and init states.
pub struct Loaded {
    pub task: Task,
    pub scene: Arc<CompiledScene>,
    pub states: InitStates,
}

pub fn load(task: Task, offscreen: usize) -> Result<Loaded> {
    let data = DataRoot::locate()?;
    let (scene, states) = libero_core::run::load(&data, &task, offscreen)?;
    Ok(Loaded { task, scene: Arc::new(scene), states })
}

/// The task of `start` loaded and its episode started: `--variation`'s scene variations join the
/// task's, its episode variations come after the pool entry; then `--set` poses.
pub fn start_episode(start: &StartArgs, offscreen: usize, replan: usize) -> Result<(Loaded, Env, Started)> {
    // Bad input is refused before the task's data is looked up (which may download it).
    let variations = match &start.variation {
        Some(file) => libero_core::run::start::read_variations(file).map_err(CliError::usage)?,
        None => Vec::new(),
    };
    let mut task = find_task(&start.task, start.suite.as_deref(), start.embodiment.as_deref())?;
    let mut extra = Vec::new();
    for v in variations {
        match v {
            Variation::Scene(v) => task.scene_variations.push(v),
            Variation::Episode(v) => extra.push(v),
        }
    }
    // Checked before the scene is compiled.
    libero_core::run::start::pool_entry(&task, start.variant)?;
    let loaded = load(task, offscreen)?;
    let mut env = Env::new(loaded.scene.clone());
    let how = Start {
        init: start.init,
        variant: start.variant,
        extra,
        sample_layout: start.sample_layout,
        stream: start.seed,
        replan,
        robot_init: start.robot_init.into(),
    };
    let started = libero_core::run::start(&mut env, &loaded.states, &loaded.task, &how)?;
    if let Some(path) = &start.set {
        apply_set_file(&mut env, path)?;
    }
    Ok((loaded, env, started))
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

fn apply_set_file(env: &mut Env, path: &Path) -> Result<()> {
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError::usage(format!("cannot read {}: {e}", path.display())))?;
    let set: SetFile = serde_json::from_str(&text).map_err(|e| CliError::usage(format!("{}: {e}", path.display())))?;
    for (name, p) in &set.fixtures {
        env.place_fixture(name, p.pos, p.quat).map_err(|e| CliError::usage(format!("{}: {e}", path.display())))?;
    }
    for (name, p) in &set.objects {
        env.set_object_pose(name, p.pos, p.quat).map_err(|e| CliError::usage(format!("{}: {e}", path.display())))?;
    }
    Ok(())
}

/// How `render` and `bench` draw their images.
#[derive(clap::Args, Clone)]
pub struct ImageArgs {
    /// Image width and height in pixels.
    #[arg(long, default_value_t = 256)]
    pub size: usize,
    /// Simplify render meshes to this error in millimetres (default 0: LIBERO's exact meshes,
    /// what policies see), to measure the speed–fidelity trade.
    #[arg(long, default_value_t = 0.0)]
    pub mesh_error: f32,
    /// Draw every frame whole instead of drawing agentview's static part once (the same
    /// images; to measure what the static layer saves).
    #[arg(long)]
    pub whole_frames: bool,
}

impl ImageArgs {
    /// The size, and how to draw, checked before anything is loaded.
    pub fn checked(&self) -> Result<(usize, Drawing)> {
        check_size(self.size)?;
        let mm = self.mesh_error;
        if !(mm >= 0.0 && mm.is_finite()) {
            return Err(CliError::usage(format!(
                "--mesh-error must be a non-negative number of millimetres, not {mm}"
            )));
        }
        Ok((self.size, Drawing { mesh_error_m: mm / 1000.0, whole_frames: self.whole_frames }))
    }
}

/// The policy registry's help, for `--policy`.
pub fn policy_help() -> String {
    format!("The policy, one of:\n{}", crate::catalog::catalog().policies.help())
}

/// The largest image side the cameras render (MuJoCo's offscreen buffer is allocated at it).
pub const MAX_IMAGE_SIZE: usize = 2048;

/// `--size`, checked before anything is loaded.
pub fn check_size(size: usize) -> Result<()> {
    if (1..=MAX_IMAGE_SIZE).contains(&size) {
        Ok(())
    } else {
        Err(CliError::usage(format!("--size {size}: images are 1 to {MAX_IMAGE_SIZE} pixels wide")))
    }
}
