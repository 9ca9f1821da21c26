//! Task registry: LIBERO's suites (`assets/suites.toml`) with stable task ids.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

const SUITES_TOML: &str = include_str!("../../assets/suites.toml");

#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    #[error("unknown suite '{0}' (expected one of: {1})")]
    UnknownSuite(String, String),
    #[error("unknown task '{0}'; `libero-integral tasks --suite all` lists the task ids")]
    UnknownTask(String),
}

#[derive(Debug, Deserialize)]
struct SuiteFile {
    kind: String,
    tasks: Vec<String>,
}

/// One task: where its scene and init states come from and how long an episode may run.
#[derive(Debug, Clone, Serialize)]
pub struct Task {
    pub id: String,
    pub suite: String,
    pub category: Option<String>,
    pub language: String,
    pub embodiment: String,
    /// Relative to the data root.
    pub bddl: PathBuf,
    #[serde(skip)]
    pub init_states: PathBuf,
    pub max_steps: u32,
}

/// The episode step cap of a LIBERO suite (the OpenVLA/openpi convention); variant suites
/// inherit their base suite's cap.
pub fn max_steps(suite: &str) -> u32 {
    for (base, cap) in [("libero_spatial", 220), ("libero_object", 280), ("libero_goal", 300), ("libero_10", 520), ("libero_90", 400)] {
        if suite == base || suite.starts_with(&format!("{base}_")) {
            return cap;
        }
    }
    520
}

pub const SUITE_NAMES: &[&str] = &["libero_10", "libero_goal", "libero_object", "libero_spatial", "libero_90", "libero", "pro", "all"];

#[derive(Debug)]
pub struct Registry {
    suites: BTreeMap<String, SuiteFile>,
    order: Vec<String>,
}

impl Registry {
    pub fn builtin() -> Self {
        let suites: BTreeMap<String, SuiteFile> = toml::from_str(SUITES_TOML).expect("assets/suites.toml is valid");
        // TOML tables come back sorted; keep the file's order, which is LIBERO's.
        let order = SUITES_TOML
            .lines()
            .filter_map(|l| l.strip_prefix('[').and_then(|r| r.strip_suffix(']')))
            .map(|s| s.trim_matches('"').to_string())
            .collect();
        Registry { suites, order }
    }

    /// Task ids and their data for a suite selector (see [`SUITE_NAMES`]).
    pub fn tasks(&self, selector: &str) -> Result<Vec<Task>, SuiteError> {
        let wanted: Vec<&String> = match selector {
            "all" => self.order.iter().collect(),
            "libero" => self.order.iter().filter(|s| self.suites[*s].kind == "libero").collect(),
            "pro" => self.order.iter().filter(|s| self.suites[*s].kind == "pro").collect(),
            s if self.suites.contains_key(s) => self.order.iter().filter(|o| *o == s).collect(),
            other => return Err(SuiteError::UnknownSuite(other.to_string(), SUITE_NAMES.join(", "))),
        };
        Ok(wanted.into_iter().flat_map(|s| self.suite_tasks(s)).collect())
    }

    fn suite_tasks(&self, suite: &str) -> Vec<Task> {
        self.suites[suite]
            .tasks
            .iter()
            .map(|name| Task {
                id: format!("{suite}/{name}"),
                suite: suite.to_string(),
                category: None,
                language: String::new(),
                embodiment: "panda".to_string(),
                bddl: PathBuf::from("bddl_files").join(suite).join(format!("{name}.bddl")),
                init_states: PathBuf::from("init_files").join(suite).join(format!("{name}.pruned_init.npz")),
                max_steps: max_steps(suite),
            })
            .collect()
    }

    pub fn task(&self, id: &str) -> Result<Task, SuiteError> {
        let (suite, _) = id.split_once('/').ok_or_else(|| SuiteError::UnknownTask(id.to_string()))?;
        if !self.suites.contains_key(suite) {
            return Err(SuiteError::UnknownTask(id.to_string()));
        }
        self.suite_tasks(suite).into_iter().find(|t| t.id == id).ok_or_else(|| SuiteError::UnknownTask(id.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn libero_has_130_tasks_in_five_suites() {
        let r = Registry::builtin();
        assert_eq!(r.tasks("libero").unwrap().len(), 130);
        assert_eq!(r.tasks("libero_90").unwrap().len(), 90);
        let t = &r.tasks("libero_10").unwrap()[0];
        assert_eq!(t.max_steps, 520);
        assert!(t.id.starts_with("libero_10/"));
        assert_eq!(max_steps("libero_goal_swap"), 300);
        assert!(r.tasks("nope").is_err());
        assert!(r.task("libero_10/nope").is_err());
    }
}
