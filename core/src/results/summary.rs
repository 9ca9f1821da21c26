//! A run's summary: success per task, category and overall with their intervals, the
//! breakdowns by dimension × level and base suite, errors by kind, a world model's scores.
//! Derived from `run.json` and `episodes.jsonl` alone ([`super::report`] writes it out).

use std::collections::{BTreeMap, HashMap};

use serde::{Deserialize, Serialize};

use crate::error::ErrorKind;
use crate::results::fingerprint::Fingerprint;
use crate::results::prediction::{self, PredictionSummary};
use crate::results::records::{EpisodeResult, RunSpec, TaskEntry};
use crate::results::stats::{self, Cells};

pub const BOOTSTRAP_REPS: usize = 10_000;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TaskSummary {
    pub id: String,
    pub category: String,
    pub embodiment: String,
    pub successes: usize,
    pub episodes: usize,
    pub rate: f64,
    pub wilson95: [f64; 2],
    pub per_seed: Vec<f64>,
    /// Episodes that ended in an error, of either kind.
    pub errors: usize,
    /// Episodes that were not run (an infrastructure error), excluded from the rates.
    #[serde(default)]
    pub not_run: usize,
    /// Mean over episodes of the track metrics, for policies that predict tracks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track_error: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track_delta_avg: Option<f64>,
    /// What the breakdowns group by (from the run's task entries).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_suite: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dimension: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<u8>,
}

impl TaskSummary {
    /// A task known only by its success rate (a published row's).
    pub fn rate_only(id: &str, rate: f64) -> TaskSummary {
        TaskSummary {
            id: id.to_string(),
            category: String::new(),
            embodiment: String::new(),
            successes: 0,
            episodes: 0,
            rate,
            wilson95: [f64::NAN; 2],
            per_seed: vec![],
            errors: 0,
            not_run: 0,
            track_error: None,
            track_delta_avg: None,
            base_suite: None,
            dimension: None,
            level: None,
        }
    }
}

pub(crate) fn mean_of(values: impl Iterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = values.collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CategorySummary {
    pub rate: f64,
    pub successes: usize,
    pub episodes: usize,
    pub wilson95: [f64; 2],
    pub per_seed: Vec<f64>,
    pub se: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Overall {
    /// Mean over seeds of the per-seed suite mean (mean over tasks of the task's rate).
    pub rate: f64,
    pub per_seed: Vec<f64>,
    pub se: f64,
    /// t-based 95% interval across seeds.
    pub ci95: [f64; 2],
    /// Episode bootstrap of the suite mean, stratified by task × seed (episodes resampled within
    /// each cell): the default, since with 3 seeds a run-level bootstrap has only 27 distinct
    /// resamples per task.
    pub bootstrap95: [f64; 2],
    /// rliable's run-level stratified bootstrap (seeds resampled within each task).
    #[serde(default)]
    pub run_bootstrap95: [f64; 2],
    pub iqm: f64,
    pub iqm_bootstrap95: [f64; 2],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub policy: String,
    pub suite: String,
    pub seeds: Vec<u64>,
    pub episodes_per_task: usize,
    pub complete: bool,
    pub tasks: Vec<TaskSummary>,
    pub categories: BTreeMap<String, CategorySummary>,
    pub overall: Overall,
    /// Episodes that ended in an error, by `error_kind` (`unknown` for records from before
    /// error kinds were written).
    #[serde(default)]
    pub errors_by_kind: BTreeMap<String, usize>,
    /// The run's protocol fingerprint (`run.json`), where it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fingerprint: Option<Fingerprint>,
    /// Mean wall time of an episode, and of it the policy server's inference time where the
    /// server reports it (openpi's `server_timing`).
    #[serde(default)]
    pub seconds_per_episode: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub server_seconds_per_episode: Option<f64>,
    /// Success per dimension and difficulty level (LIBERO-Plus) or perturbation and shift.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub by_level: BTreeMap<String, BTreeMap<String, CategorySummary>>,
    /// Success per base suite and dimension (LIBERO-PRO's table; LIBERO-Plus per suite).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub by_base_suite: BTreeMap<String, BTreeMap<String, CategorySummary>>,
    /// Each task's success rate in task order (for one episode per task, LIBERO-Plus's
    /// per-variant success vector).
    #[serde(default)]
    pub success_vector: Vec<f64>,
    /// A selection run's world-model predictions against the true futures (`score=`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_model: Option<PredictionSummary>,
}

impl Summary {
    /// Episodes run to a verdict, and those of them that ended in the policy's error, by kind.
    pub fn policy_errors(&self) -> (usize, BTreeMap<String, usize>) {
        let run = self.tasks.iter().map(|t| t.episodes).sum();
        let policy =
            self.errors_by_kind.iter().filter(|(k, _)| ErrorKind::from_name(k).is_some_and(ErrorKind::is_policy_fault));
        (run, policy.map(|(k, n)| (k.clone(), *n)).collect())
    }
}

/// A success rate; none (NaN, `null` in JSON, "–" in tables) without episodes.
fn rate(k: usize, n: usize) -> f64 {
    if n == 0 { f64::NAN } else { k as f64 / n as f64 }
}

/// The outcomes of one run on its grid: `cells[task][seed][episode]`; missing episodes and
/// episodes that were not run (an infrastructure error) are left out.
pub fn cells(spec: &RunSpec, episodes: &[EpisodeResult]) -> Cells {
    let mut by_key: HashMap<(&str, u64, usize), bool> = HashMap::new();
    for r in episodes.iter().filter(|r| r.finished()) {
        by_key.insert((r.task.as_str(), r.seed, r.episode), r.success);
    }
    spec.tasks
        .iter()
        .map(|t| {
            spec.seeds
                .iter()
                .map(|&s| {
                    (0..spec.episodes_per_task).filter_map(|e| by_key.get(&(t.id.as_str(), s, e)).copied()).collect()
                })
                .collect()
        })
        .collect()
}

pub fn summarize(spec: &RunSpec, episodes: &[EpisodeResult]) -> Summary {
    let grid = cells(spec, episodes);
    let count = |keep: &dyn Fn(&EpisodeResult) -> bool| {
        episodes.iter().filter(|r| keep(r)).fold(HashMap::<&str, usize>::new(), |mut m, r| {
            *m.entry(r.task.as_str()).or_default() += 1;
            m
        })
    };
    let errors = count(&|r| r.error.is_some());
    let not_run = count(&|r| !r.finished());
    // LIBERO-INTEGRAL's categories; else LIBERO-Plus's dimensions and LIBERO-PRO's perturbations;
    // else the suite.
    let category_of = |t: &TaskEntry| {
        t.category
            .clone()
            .or_else(|| t.dimension.clone())
            .unwrap_or_else(|| t.id.split('/').next().unwrap_or("").to_string())
    };
    let mut tasks = Vec::new();
    for (t, seeds) in spec.tasks.iter().zip(&grid) {
        let all: Vec<bool> = seeds.concat();
        let k = all.iter().filter(|s| **s).count();
        tasks.push(TaskSummary {
            id: t.id.clone(),
            category: category_of(t),
            embodiment: t.embodiment.clone(),
            successes: k,
            episodes: all.len(),
            rate: rate(k, all.len()),
            wilson95: stats::wilson(k, all.len()),
            // A seed with no episode of the task (an incomplete run) has no rate: NaN, `null` in JSON.
            per_seed: seeds
                .iter()
                .map(|c| if c.is_empty() { f64::NAN } else { rate(c.iter().filter(|s| **s).count(), c.len()) })
                .collect(),
            errors: errors.get(t.id.as_str()).copied().unwrap_or(0),
            not_run: not_run.get(t.id.as_str()).copied().unwrap_or(0),
            track_error: mean_of(episodes.iter().filter(|r| r.task == t.id).filter_map(|r| r.track_error)),
            track_delta_avg: mean_of(episodes.iter().filter(|r| r.task == t.id).filter_map(|r| r.track_delta_avg)),
            base_suite: t.base_suite.clone(),
            dimension: t.dimension.clone(),
            level: t.level,
        });
    }
    let mut categories = BTreeMap::new();
    for t in &tasks {
        categories.entry(t.category.clone()).or_insert_with(Vec::new).push(t);
    }
    // Each seed's mean over the tasks that have episodes of it (not counting missing ones as 0).
    let per_seed_mean = |members: &[&TaskSummary]| -> Vec<f64> {
        (0..spec.seeds.len())
            .map(|s| {
                let rates: Vec<f64> = members.iter().map(|t| t.per_seed[s]).filter(|r| r.is_finite()).collect();
                if rates.is_empty() { f64::NAN } else { rates.iter().sum::<f64>() / rates.len() as f64 }
            })
            .collect()
    };
    let group = |members: &[&TaskSummary]| {
        let (k, n) = members.iter().fold((0, 0), |(k, n), t| (k + t.successes, n + t.episodes));
        let per_seed = per_seed_mean(members);
        let s = stats::seed_summary(&per_seed);
        CategorySummary {
            rate: rate(k, n),
            successes: k,
            episodes: n,
            wilson95: stats::wilson(k, n),
            per_seed,
            se: s.se,
        }
    };
    let categories = categories.into_iter().map(|(name, members)| (name, group(&members))).collect();
    let (by_level, by_base_suite) = by_dimension(&tasks, &group);
    let all: Vec<&TaskSummary> = tasks.iter().collect();
    let per_seed = per_seed_mean(&all);
    let s = stats::seed_summary(&per_seed);
    let (boot_mean, boot_iqm) = stats::bootstrap(&grid, BOOTSTRAP_REPS, 0);
    let expected = super::grid::Grid::new(spec).len();
    Summary {
        policy: spec.policy.clone(),
        suite: spec.suite.clone(),
        seeds: spec.seeds.clone(),
        episodes_per_task: spec.episodes_per_task * spec.seeds.len(),
        complete: grid.iter().flatten().map(Vec::len).sum::<usize>() == expected,
        categories,
        overall: Overall {
            rate: s.mean,
            per_seed,
            se: s.se,
            ci95: s.ci95,
            bootstrap95: boot_mean,
            run_bootstrap95: stats::bootstrap_runs(&grid, BOOTSTRAP_REPS, 0),
            iqm: stats::suite_iqm(&grid),
            iqm_bootstrap95: boot_iqm,
        },
        seconds_per_episode: mean_of(episodes.iter().filter(|r| r.finished()).map(|r| r.seconds)),
        server_seconds_per_episode: mean_of(episodes.iter().filter_map(|r| r.server_seconds)),
        errors_by_kind: episodes.iter().filter(|r| r.error.is_some()).fold(BTreeMap::new(), |mut m, r| {
            *m.entry(r.error_kind.map_or("unknown", |k| k.name()).to_string()).or_default() += 1;
            m
        }),
        success_vector: tasks.iter().map(|t| t.rate).collect(),
        world_model: prediction::summarize(episodes),
        fingerprint: None,
        by_level,
        by_base_suite,
        tasks,
    }
}

type Table = BTreeMap<String, BTreeMap<String, CategorySummary>>;

/// Success by dimension × level (`L1` … `L5`), and by base suite × dimension, for tasks that have
/// a dimension but no LIBERO-INTEGRAL category; `summarize` turns a group of tasks into a cell.
fn by_dimension(tasks: &[TaskSummary], summarize: &dyn Fn(&[&TaskSummary]) -> CategorySummary) -> (Table, Table) {
    let variants: Vec<&TaskSummary> =
        tasks.iter().filter(|t| t.dimension.is_some() && t.dimension.as_deref() == Some(t.category.as_str())).collect();
    let mut levels: BTreeMap<(String, String), Vec<&TaskSummary>> = BTreeMap::new();
    let mut suites: BTreeMap<(String, String), Vec<&TaskSummary>> = BTreeMap::new();
    for t in &variants {
        let dim = t.dimension.clone().unwrap_or_default();
        if let Some(l) = t.level {
            levels.entry((dim.clone(), format!("L{l}"))).or_default().push(t);
        }
        if let Some(b) = &t.base_suite {
            suites.entry((b.clone(), dim)).or_default().push(t);
        }
    }
    let table = |groups: BTreeMap<(String, String), Vec<&TaskSummary>>| {
        let mut out = Table::new();
        for ((row, col), members) in groups {
            out.entry(row).or_default().insert(col, summarize(&members));
        }
        out
    };
    let by_suite = table(suites);
    // One base suite says nothing the category table does not.
    (table(levels), if by_suite.len() > 1 { by_suite } else { Table::new() })
}
