//! The one way an episode starts, for `eval`, `rollout`, `render`, `bench` and the tests: the
//! task's scene and init states loaded, the episode's variations chosen (the task's own, its pool
//! entry, any extra), the environment reset to a stored init state or a sampled layout, the
//! variations applied, and what the policy is told about the task.

use std::path::Path;

use libero_interface::TaskInfo;
use rand::SeedableRng;

use crate::data::DataRoot;
use crate::error::{EpisodeError, ErrorKind};
use crate::observe::noise::EpisodeNoise;
use crate::sim::{BuildError, CompiledScene, Env, EnvError, InitStates};
use crate::task::variation::RobotInitMode;
use crate::task::{EpisodeVariation, Task};

/// Why a task could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error(transparent)]
    Scene(#[from] BuildError),
    #[error(transparent)]
    Data(#[from] crate::data::AssetError),
    #[error(transparent)]
    InitStates(#[from] crate::sim::init_states::InitStateError),
    #[error("task '{task}' cannot run here, it needs {}", missing.join("; "))]
    Unavailable { task: String, missing: Vec<String> },
}

impl LoadError {
    pub fn kind(&self) -> ErrorKind {
        match self {
            LoadError::Scene(BuildError::Data(_))
            | LoadError::Data(_)
            | LoadError::InitStates(_)
            | LoadError::Unavailable { .. } => ErrorKind::Data,
            LoadError::Scene(_) => ErrorKind::Scene,
        }
    }
}

/// Why an episode could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error("--variant {variant}: task '{task}' has {count} variants")]
    NoVariant { variant: usize, task: String, count: usize },
    #[error(transparent)]
    Reset(EnvError),
    #[error("{variation} variation: {source}")]
    Variation { variation: &'static str, source: EnvError },
    #[error("perturbation at reset: {0}")]
    Perturbation(EnvError),
}

impl StartError {
    pub fn kind(&self) -> ErrorKind {
        match self {
            StartError::Reset(
                EnvError::InitState(crate::sim::init_states::InitStateError::Read { .. }) | EnvError::InitLayout { .. },
            ) => ErrorKind::Data,
            _ => ErrorKind::Scene,
        }
    }
}

impl From<&StartError> for EpisodeError {
    fn from(e: &StartError) -> Self {
        EpisodeError::new(e.kind(), e)
    }
}

/// A task's compiled scene and stored init states; `offscreen` is the largest image size that
/// renderers of the scene may use.
pub fn load(data: &DataRoot, task: &Task, offscreen: usize) -> Result<(CompiledScene, InitStates), LoadError> {
    Ok((load_scene(data, task, offscreen)?, load_states(data, task)?))
}

/// A task's compiled scene (see [`load`]).
pub fn load_scene(data: &DataRoot, task: &Task, offscreen: usize) -> Result<CompiledScene, LoadError> {
    let missing = crate::run::availability::Availability::new(data).missing(task);
    if !missing.is_empty() {
        return Err(LoadError::Unavailable { task: task.id.clone(), missing });
    }
    Ok(crate::sim::build(data, &task.bddl, &task.embodiment, offscreen, &task.scene_variations)?)
}

/// A task's stored init states.
pub fn load_states(data: &DataRoot, task: &Task) -> Result<InitStates, LoadError> {
    Ok(InitStates::load(&data.file(&task.init_states)?)?)
}

/// Which stored init state episode `episode` of seed `seed` uses, with `per_seed` episodes per
/// seed and `n_states` states in the file: seeds take consecutive blocks, wrapping around.
pub fn init_index(seed: u64, episode: usize, per_seed: usize, n_states: usize) -> usize {
    ((seed as usize).wrapping_mul(per_seed).wrapping_add(episode)) % n_states.max(1)
}

/// The random stream of an episode (fixtures, policy noise), from its identity alone (FNV-1a),
/// so it does not depend on worker threads or order. A change to this mapping (or to
/// `init_index`) must bump `results::fingerprint::SEED_MAPPING_VERSION`.
pub fn episode_seed(task: &str, seed: u64, episode: usize) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in format!("{task}/{seed}/{episode}").bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Which start of a task's episode.
#[derive(Debug, Clone, Default)]
pub struct Start {
    /// The stored init state.
    pub init: usize,
    /// The entry of the task's variant pool, if it has one.
    pub variant: usize,
    /// Applied after the task's own and the pool entry (`--variation` files).
    pub extra: Vec<EpisodeVariation>,
    /// Place objects with LIBERO's samplers instead of loading the init state (as a Layout
    /// variation does).
    pub sample_layout: bool,
    /// The episode's random stream: fixture placement, sampled layouts, policy noise.
    pub stream: u64,
    /// Actions of each chunk executed before the policy is asked again.
    pub replan: usize,
    /// How a robot-init variation starts the arm.
    pub robot_init: RobotInitMode,
}

impl Start {
    /// Episode `episode` of seed `seed` as an evaluation runs it, with `per_seed` episodes per
    /// seed: init state and pool entry by [`init_index`], the random stream by
    /// [`episode_seed`].
    pub fn for_eval(task: &Task, seed: u64, episode: usize, per_seed: usize, n_states: usize, replan: usize) -> Start {
        Start {
            init: init_index(seed, episode, per_seed, n_states),
            variant: init_index(seed, episode, per_seed, task.pool.len()),
            stream: episode_seed(&task.id, seed, episode),
            replan,
            ..Start::default()
        }
    }
}

/// An episode that has started.
#[derive(Debug, Clone)]
pub struct Started {
    /// The init state it was reset to (also when the layout was sampled).
    pub init_index: usize,
    /// The entry of the task's variant pool it started with.
    pub variant: usize,
    /// What the policy is told (pass it, with `stream`, to `Policy::reset`).
    pub info: TaskInfo,
    pub stream: u64,
    /// LIBERO-Plus's sensor noise on agentview images, if the episode has it.
    pub agentview_noise: Option<EpisodeNoise>,
    /// What happens during the episode (`run::perturb`), its static cases already staged.
    pub perturbations: crate::run::perturb::Runtime,
}

/// Entry `variant` of the task's variant pool (none for a task without one).
pub fn pool_entry(task: &Task, variant: usize) -> Result<Option<&EpisodeVariation>, StartError> {
    if task.pool.is_empty() {
        return Ok(None);
    }
    task.pool.get(variant).map(Some).ok_or_else(|| StartError::NoVariant {
        variant,
        task: task.id.clone(),
        count: task.pool.len(),
    })
}

/// Resets `env` (on `task`'s scene, whose init states are `states`) and applies the episode's
/// variations.
pub fn start(env: &mut Env, states: &InitStates, task: &Task, how: &Start) -> Result<Started, StartError> {
    let mut variations: Vec<&EpisodeVariation> = task.variations.iter().collect();
    variations.extend(pool_entry(task, how.variant)?);
    variations.extend(&how.extra);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(how.stream);
    let reset = if how.sample_layout || variations.contains(&&EpisodeVariation::Layout) {
        env.reset_sampled(&mut rng)
    } else {
        env.reset_to_state(states, how.init, &mut rng)
    };
    reset.map_err(StartError::Reset)?;
    for v in &variations {
        env.apply(v, how.robot_init).map_err(|source| StartError::Variation { variation: v.name(), source })?;
    }
    let instruction =
        variations.iter().find_map(|v| v.instruction()).unwrap_or(&env.scene().problem.language).to_string();
    let info = TaskInfo {
        id: task.id.clone(),
        instruction,
        libero_language: task.libero_language(&env.scene().problem.language),
        embodiment: task.embodiment.clone(),
        max_steps: task.max_steps,
        replan: how.replan.max(1),
        cameras: libero_interface::View::all_names(),
    };
    let agentview_noise = variations.iter().find_map(|v| match v {
        EpisodeVariation::SensorNoise(n) => Some(EpisodeNoise { noise: *n, seed: how.stream }),
        _ => None,
    });
    let mut perturbations: Vec<_> = variations
        .iter()
        .filter_map(|v| match v {
            EpisodeVariation::Perturbation(p) => Some(p.clone()),
            _ => None,
        })
        .collect();
    // A LIBERO-PRO 2.0 instance's own `:perturbation_config`.
    let problem = &env.scene().problem;
    perturbations
        .extend(problem.perturbation.iter().flat_map(|c| crate::task::pro2::release::perturbations(c, problem)));
    // Static cases are part of the reset (LIBERO-PRO 2.0's `apply_static`, before settling).
    let mut perturbations =
        crate::run::perturb::Runtime::new(&perturbations, how.stream, &info.instruction, env.scene());
    perturbations.at_reset(env).map_err(StartError::Perturbation)?;
    Ok(Started { init_index: how.init, variant: how.variant, info, stream: how.stream, agentview_noise, perturbations })
}

/// A variations file (`--variation FILE`): `variations = [...]`.
pub fn read_variations(file: &Path) -> Result<Vec<crate::task::Variation>, String> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct VariationFile {
        variations: Vec<crate::task::Variation>,
    }
    let text = std::fs::read_to_string(file).map_err(|e| format!("cannot read {}: {e}", file.display()))?;
    let parsed: VariationFile = toml::from_str(&text).map_err(|e| format!("{}: {}", file.display(), e.message()))?;
    Ok(parsed.variations)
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
