//! The records a run keeps: what identifies it (`RunSpec`, stored in `run.json`), its tasks and
//! one line per finished episode (`EpisodeResult`, in `episodes.jsonl`). Read and written only
//! by [`super::run_dir`].

use libero_interface::Decision;
use serde::{Deserialize, Serialize};

use crate::error::{EpisodeError, ErrorKind};
use crate::task::variation::RobotInitMode;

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
    /// The named protocol the run follows (`openpi`, `plus`, `tract`; see `run::preset`).
    #[serde(default = "default_protocol")]
    pub protocol: String,
    #[serde(default, skip_serializing_if = "RobotInitMode::is_default")]
    pub robot_init: RobotInitMode,
    /// One shard of a run split for a cluster (`eval --shard K/N`): the run holds only its cells.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
}

impl TaskEntry {
    pub fn of(task: &crate::task::Task) -> TaskEntry {
        TaskEntry {
            id: task.id.clone(),
            category: task.category.clone(),
            embodiment: task.embodiment.clone(),
            max_steps: task.max_steps,
            base_suite: Some(task.base_suite.clone()),
            dimension: task.dimension.clone(),
            level: task.level,
        }
    }
}

fn default_protocol() -> String {
    "openpi".into()
}

/// A task of a run, with what the report needs to know about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskEntry {
    pub id: String,
    pub category: Option<String>,
    pub embodiment: String,
    pub max_steps: u32,
    /// The LIBERO suite it is or perturbs, LIBERO-Plus's dimension or LIBERO-PRO's perturbation,
    /// and LIBERO-Plus's level: what the report groups by.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_suite: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dimension: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<u8>,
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
    /// The episode's own time: reset to verdict, the policy's calls included.
    pub seconds: f64,
    /// Time spent before it on what the worker could not reuse from its last episode:
    /// compiling or waiting for the scene, a new environment, renderers and their uploads,
    /// init states (0 when all was kept: the same scene as the episode before).
    #[serde(default)]
    pub setup_seconds: f64,
    pub error: Option<String>,
    /// What kind of error `error` is (see [`ErrorKind`]); absent when there was none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_kind: Option<ErrorKind>,
    /// For policies that predict tracks: mean pixel error against the executed motion's
    /// ground truth, and TAP-Vid's δ_avg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track_error: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track_delta_avg: Option<f64>,
    /// A selection policy's decisions: every candidate's score and the one executed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub decisions: Vec<Decision>,
    /// Of `seconds`, the time the policy server spent inferring (openpi's `server_timing`),
    /// where the server reports it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub server_seconds: Option<f64>,
    /// Perturbations that started and ended during the episode, with their policy steps.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub perturbations: Vec<crate::run::perturb::Event>,
}

impl EpisodeResult {
    /// Whether the episode ran to a verdict: a success, or a failure that is the policy's (the
    /// step cap, or an error of a policy-fault kind). Other errors mean it was not run.
    pub fn finished(&self) -> bool {
        self.error_kind.is_none_or(|k| k.is_policy_fault())
    }

    /// Whether two records of one episode tell the same outcome.
    pub(super) fn agrees(&self, other: &EpisodeResult) -> bool {
        (self.success, self.steps, self.init_index, self.error_kind)
            == (other.success, other.steps, other.init_index, other.error_kind)
    }

    /// An episode that ended before it ran (or with nothing but an error).
    pub fn failed(task: &str, seed: u64, episode: usize, init_index: usize, error: EpisodeError) -> Self {
        EpisodeResult {
            task: task.to_string(),
            seed,
            episode,
            init_index,
            success: false,
            steps: 0,
            seconds: 0.0,
            setup_seconds: 0.0,
            error: Some(error.message),
            error_kind: Some(error.kind),
            track_error: None,
            track_delta_avg: None,
            decisions: vec![],
            server_seconds: None,
            perturbations: vec![],
        }
    }
}

/// Shard `index` of `count`, counted from 1 as Slurm array tasks and the contract count them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// `K/N` with 1 ≤ K ≤ N.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let bad = || format!("--shard {text}: expected K/N with 1 ≤ K ≤ N (e.g. 2/8), or auto");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) =
            (k.trim().parse::<usize>().map_err(|_| bad())?, n.trim().parse::<usize>().map_err(|_| bad())?);
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_arguments_are_checked() {
        assert_eq!(Shard::parse("2/8"), Ok(Shard { index: 2, count: 8 }));
        for bad in ["0/4", "5/4", "2", "a/b", "1/0"] {
            assert!(Shard::parse(bad).unwrap_err().contains("expected K/N"), "{bad}");
        }
    }
}
