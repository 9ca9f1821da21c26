//! Published results as rows beside a run (`compare --reference`): the TrAct paper's
//! LIBERO-INTEGRAL tables, LIBERO-Plus's and LIBERO-PRO's leaderboards (`assets/references.toml`,
//! each row with its source).

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::results::summary::{CategorySummary, Overall, Summary, TaskSummary};

const REFERENCES_TOML: &str = include_str!("../../../assets/references.toml");

#[derive(Debug, Deserialize)]
struct File {
    reference: Vec<Reference>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reference {
    /// The benchmark it reports: `integral`, `plus` or `pro`.
    pub suite: String,
    pub name: String,
    pub source: String,
    pub overall: f64,
    pub categories: BTreeMap<String, f64>,
    #[serde(default)]
    pub tasks: BTreeMap<String, f64>,
    /// LIBERO-PRO's cells, `SUITE/PERTURBATION`.
    #[serde(default)]
    pub base_suites: BTreeMap<String, f64>,
}

/// The benchmark a run's suite selector belongs to, if any has published rows.
pub fn benchmark_of(suite: &str) -> Option<&'static str> {
    let head = suite.split(':').next().unwrap_or(suite);
    let pro = crate::task::Registry::builtin().tasks("pro").ok()?.iter().any(|t| t.suite == head);
    match head {
        "integral" => Some("integral"),
        "plus" => Some("plus"),
        "pro" => Some("pro"),
        "pro2" => Some("pro2"),
        _ if pro => Some("pro"),
        _ => None,
    }
}

/// The published rows of `benchmark` (`integral`, `plus` or `pro`).
pub fn references(benchmark: &str) -> Vec<Reference> {
    let file: File = toml::from_str(REFERENCES_TOML).expect("assets/references.toml is valid");
    file.reference.into_iter().filter(|r| r.suite == benchmark).collect()
}

fn cell(rate: f64) -> CategorySummary {
    CategorySummary { rate, successes: 0, episodes: 0, wilson95: [f64::NAN; 2], per_seed: vec![], se: f64::NAN }
}

impl Reference {
    /// The row as a summary with rates only (no episodes, seeds or intervals), for the tables.
    pub fn summary(&self) -> Summary {
        let tasks = self.tasks.iter().map(|(id, rate)| TaskSummary::rate_only(id, *rate)).collect();
        let mut by_base_suite: BTreeMap<String, BTreeMap<String, CategorySummary>> = BTreeMap::new();
        for (key, rate) in &self.base_suites {
            if let Some((suite, dim)) = key.split_once('/') {
                by_base_suite.entry(suite.to_string()).or_default().insert(dim.to_string(), cell(*rate));
            }
        }
        Summary {
            policy: self.name.clone(),
            suite: self.suite.clone(),
            seeds: vec![],
            episodes_per_task: 0,
            complete: true,
            tasks,
            categories: self.categories.iter().map(|(k, v)| (k.clone(), cell(*v))).collect(),
            overall: Overall {
                rate: self.overall,
                per_seed: vec![],
                se: f64::NAN,
                ci95: [f64::NAN; 2],
                bootstrap95: [f64::NAN; 2],
                run_bootstrap95: [f64::NAN; 2],
                iqm: f64::NAN,
                iqm_bootstrap95: [f64::NAN; 2],
            },
            errors_by_kind: BTreeMap::new(),
            fingerprint: None,
            world_model: None,
            seconds_per_episode: None,
            server_seconds_per_episode: None,
            by_level: BTreeMap::new(),
            by_base_suite,
            success_vector: vec![],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_benchmark_has_its_published_rows() {
        let integral = references("integral");
        assert_eq!(
            integral.iter().map(|r| r.name.as_str()).collect::<Vec<_>>(),
            ["pi0.5 (TrAct paper)", "VLAT (TrAct paper)", "VLAT+AWM (TrAct paper)", "TrAct (TrAct paper)"]
        );
        let tract = &integral[3];
        assert_eq!((tract.overall, tract.categories["UR5"], tract.tasks.len()), (0.55, 0.5, 20));
        let ids: Vec<String> =
            crate::task::Registry::builtin().tasks("integral").unwrap().into_iter().map(|t| t.id).collect();
        assert!(tract.tasks.keys().all(|k| ids.contains(k)), "per-task rows name LIBERO-INTEGRAL's ids");
        let plus = references("plus");
        assert_eq!(plus.len(), 11);
        assert_eq!(plus[0].categories.len(), 7);
        let pro = references("pro");
        assert!(pro.iter().all(|r| r.base_suites.keys().all(|k| k.starts_with("libero_"))));
        assert_eq!(benchmark_of("plus:camera,level=5"), Some("plus"));
        assert_eq!(benchmark_of("libero_goal_swap"), Some("pro"));
        assert_eq!(benchmark_of("libero_goal"), None);
        assert_eq!(benchmark_of("pro2:dynamic"), Some("pro2"));
    }
}
