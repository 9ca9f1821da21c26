//! Task registry: LIBERO's and LIBERO-PRO's suites (`assets/suites.toml`), LIBERO-INTEGRAL
//! (`assets/suites/integral.toml`) and LIBERO-Plus (from its package, [`crate::task::plus`]), with
//! stable task ids.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use serde::{Deserialize, Serialize};

use crate::task::plus::{self, PlusData};
use crate::task::suite_file;
use crate::task::variation::{EpisodeVariation, SceneVariation};

const SUITES_TOML: &str = include_str!("../../../assets/suites.toml");
const INTEGRAL_TOML: &str = include_str!("../../../assets/suites/integral.toml");

#[derive(Debug, thiserror::Error)]
pub enum SuiteError {
    #[error("unknown suite '{0}' (expected one of: {1})")]
    UnknownSuite(String, String),
    #[error("unknown task '{0}'; `libero-integral tasks --suite all` lists the task ids")]
    UnknownTask(String),
    #[error("suite file {file}: {message}")]
    File { file: PathBuf, message: String },
    /// LIBERO-Plus's package files are missing or unreadable.
    #[error("{0}")]
    PlusData(String),
    #[error("the LIBERO-Plus suite needs the data root, which this registry was made without")]
    NoData,
    /// The LIBERO-PRO 2.0 checkout is unreadable or not the pinned one.
    #[error(transparent)]
    Pro2(#[from] crate::task::pro2::ManifestError),
    /// A LIBERO-PRO 2.0 task only its checkout lists.
    #[error("{0}")]
    NeedsCheckout(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    kind: String,
    /// LIBERO-PRO's perturbation kind.
    perturbation: Option<String>,
    /// Whether LIBERO-PRO's paper reports the suite (false: an extra the package ships).
    published: Option<bool>,
    /// The shift of the position-shift suites (x0.1 … x0.5 → 1 … 5).
    level: Option<u8>,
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
    /// The LIBERO suite the task is (or perturbs): `libero_goal`, ...
    pub base_suite: String,
    /// LIBERO-Plus's dimension (`Camera Viewpoints`, ...) or LIBERO-PRO's perturbation kind
    /// (`Position`, ...); `None` for LIBERO's own tasks.
    pub dimension: Option<String>,
    /// LIBERO-Plus's difficulty level (1–5), or a LIBERO-PRO position shift's size.
    pub level: Option<u8>,
    /// For LIBERO-PRO: whether its paper reports the suite.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub published: Option<bool>,
    /// Whether the data it needs is installed, and if not what is missing (filled in by
    /// `run::availability`; true until checked).
    pub available: bool,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub missing: Vec<String>,
    /// Episodes per task and seed the suite asks for.
    #[serde(skip)]
    pub episodes: Option<usize>,
    /// Applied when the scene is built.
    #[serde(skip)]
    pub scene_variations: Vec<SceneVariation>,
    /// Applied to every episode.
    #[serde(skip)]
    pub variations: Vec<EpisodeVariation>,
    /// A LIBERO-PRO 2.0 task's case (`case_id`, `case_kind`, mechanism, trigger).
    #[serde(flatten)]
    pub case: Option<crate::task::pro2::CaseInfo>,
    /// Variants of which each episode draws one (entry `(seed × episodes + episode) mod len`, as
    /// for init states).
    #[serde(skip)]
    pub pool: Vec<EpisodeVariation>,
}

impl Task {
    /// The instruction a variation gives instead of the BDDL's `:language`, if any: a
    /// paraphrase (Language), else a new goal's (Task).
    pub fn paraphrase(&self) -> Option<&str> {
        self.variations.iter().find_map(|v| v.instruction()).or_else(|| {
            self.scene_variations.iter().find_map(|v| match v {
                SceneVariation::Task { instruction, .. } => Some(instruction.as_str()),
                _ => None,
            })
        })
    }

    /// LIBERO's `task.language`: `grab_language_from_filename` applied to the BDDL file name.
    /// LIBERO-Plus reads a language variant's from its BDDL instead (`bddl_language`, lower-cased
    /// as `bddl.parsing.scan_tokens` reads it), and for its other tasks would keep the task name's
    /// `_view_…` or `_light_N` suffix in the text; that quirk is left out: they get their base
    /// task's. A LIBERO-PRO 2.0 task gets its base task's (a released instance's file name
    /// carries its case).
    pub fn libero_language(&self, bddl_language: &str) -> String {
        let name = self.id.rsplit('/').next().unwrap_or_default();
        match self.plus_name() {
            Some(n) if matches!(n.stem, plus::Stem::Language(_)) => {
                bddl_language.split_whitespace().collect::<Vec<_>>().join(" ").to_lowercase()
            }
            Some(n) => libero_language(&format!("{}.bddl", n.base)),
            None if self.suite == "pro2" => libero_language(&format!("{name}.bddl")),
            None => {
                let file = self.bddl.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
                libero_language(&file)
            }
        }
    }

    /// Whether [`Task::libero_language`] reads the BDDL's `:language` (a LIBERO-Plus language
    /// variant's) rather than a file name alone.
    pub fn libero_language_reads_bddl(&self) -> bool {
        self.plus_name().is_some_and(|n| matches!(n.stem, plus::Stem::Language(_)))
    }

    /// A LIBERO-Plus task's parsed name.
    fn plus_name(&self) -> Option<plus::Name> {
        (self.suite == "plus").then(|| plus::Name::parse(self.id.rsplit('/').next().unwrap_or_default()).ok()).flatten()
    }

    /// A task of LIBERO's layout with nothing varied.
    fn new(id: String, suite: &str, base_suite: &str, bddl: PathBuf, init_states: PathBuf, max_steps: u32) -> Task {
        Task {
            id,
            suite: suite.to_string(),
            category: None,
            language: String::new(),
            embodiment: "panda".to_string(),
            base_suite: base_suite.to_string(),
            bddl,
            init_states,
            max_steps,
            dimension: None,
            level: None,
            published: None,
            available: true,
            missing: vec![],
            episodes: None,
            scene_variations: vec![],
            variations: vec![],
            pool: vec![],
            case: None,
        }
    }
}

/// LIBERO's `grab_language_from_filename`, quirks included: LIBERO-100 names drop everything up
/// to `SCENEn_` (two digits only for `SCENE10`), underscores become spaces.
fn libero_language(file: &str) -> String {
    let rest = if file.starts_with(|c: char| c.is_ascii_uppercase()) {
        let skip = if file.contains("SCENE10") { 8 } else { 7 };
        let at = file.find("SCENE").map_or(skip - 1, |i| i + skip);
        file.get(at..).unwrap_or("")
    } else {
        file
    };
    let words = rest.replace('_', " ");
    match words.find(".bddl") {
        Some(end) => words[..end].to_string(),
        None => words[..words.len().saturating_sub(1)].to_string(),
    }
}

/// The episode step cap of a LIBERO suite (the OpenVLA/openpi convention); variant suites
/// inherit their base suite's cap.
pub fn max_steps(suite: &str) -> u32 {
    for (base, cap) in
        [("libero_spatial", 220), ("libero_object", 280), ("libero_goal", 300), ("libero_10", 520), ("libero_90", 400)]
    {
        if suite == base || suite.starts_with(&format!("{base}_")) {
            return cap;
        }
    }
    520
}

/// The text of the suite file a selector's tasks come from, for a run's fingerprint: a suite
/// file's own, LIBERO-INTEGRAL's, or `assets/suites.toml` (LIBERO and LIBERO-PRO). LIBERO-Plus's
/// task list is its package's, which the data fingerprint covers, with the levels committed here.
pub fn suite_source(selector: &str) -> String {
    let base = if selector.ends_with(".toml") { selector } else { selector.split(':').next().unwrap_or(selector) };
    match base {
        "integral" => INTEGRAL_TOML.to_string(),
        "plus" => crate::task::plus::LEVELS_TOML.to_string(),
        path if path.ends_with(".toml") => std::fs::read_to_string(path).unwrap_or_default(),
        _ => SUITES_TOML.to_string(),
    }
}

pub const SUITE_NAMES: &[&str] = &[
    "integral",
    "libero_10",
    "libero_goal",
    "libero_object",
    "libero_spatial",
    "libero_90",
    "libero",
    "pro",
    "plus",
    "pro2",
    "all",
    "a LIBERO-PRO suite (libero_goal_swap, ...)",
    "a suite file (.toml)",
];

/// The LIBERO suite a suite name starts with.
fn base_suite_of(suite: &str) -> String {
    ["libero_spatial", "libero_object", "libero_goal", "libero_10", "libero_90"]
        .into_iter()
        .find(|b| suite == *b || suite.starts_with(&format!("{b}_")))
        .unwrap_or(suite)
        .to_string()
}

#[derive(Debug)]
pub struct Registry {
    suites: BTreeMap<String, SuiteFile>,
    order: Vec<String>,
    /// The data root LIBERO-Plus's task list is read from, on first use.
    data: Option<PathBuf>,
    plus: OnceLock<Result<PlusData, String>>,
}

impl Registry {
    /// The registry with LIBERO-Plus's tasks read from the data root `root` when asked for.
    pub fn with_data(root: &Path) -> Self {
        Registry { data: Some(root.to_path_buf()), ..Self::builtin() }
    }

    fn plus_data(&self) -> Result<&PlusData, SuiteError> {
        let root = self.data.as_ref().ok_or(SuiteError::NoData)?;
        self.plus
            .get_or_init(|| PlusData::load(root).map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|e| SuiteError::PlusData(e.clone()))
    }

    pub fn builtin() -> Self {
        let suites: BTreeMap<String, SuiteFile> = toml::from_str(SUITES_TOML).expect("assets/suites.toml is valid");
        // TOML tables come back sorted; keep the file's order, which is LIBERO's.
        let order = SUITES_TOML
            .lines()
            .filter_map(|l| l.strip_prefix('[').and_then(|r| r.strip_suffix(']')))
            .map(|s| s.trim_matches('"').to_string())
            .collect();
        Registry { suites, order, data: None, plus: OnceLock::new() }
    }

    /// Task ids and their data for a suite selector (see [`SUITE_NAMES`]).
    pub fn tasks(&self, selector: &str) -> Result<Vec<Task>, SuiteError> {
        if selector == "integral" {
            return suite_file::tasks(self, INTEGRAL_TOML, Path::new("assets/suites/integral.toml"));
        }
        if selector.ends_with(".toml") {
            let file = Path::new(selector);
            let text = std::fs::read_to_string(file)
                .map_err(|e| SuiteError::File { file: file.to_path_buf(), message: e.to_string() })?;
            return suite_file::tasks(self, &text, file);
        }
        let wanted: Vec<&String> = match selector {
            "all" => self.order.iter().collect(),
            "libero" => self.order.iter().filter(|s| self.suites[*s].kind == "libero").collect(),
            "pro" => self.order.iter().filter(|s| self.suites[*s].kind == "pro").collect(),
            "plus" => return self.plus_tasks(None),
            "pro2" => return self.pro2_tasks(),
            s if self.suites.contains_key(s) => self.order.iter().filter(|o| *o == s).collect(),
            other => return Err(SuiteError::UnknownSuite(other.to_string(), SUITE_NAMES.join(", "))),
        };
        Ok(wanted.into_iter().flat_map(|s| self.suite_tasks(s)).collect())
    }

    fn suite_tasks(&self, suite: &str) -> Vec<Task> {
        let file = &self.suites[suite];
        file.tasks
            .iter()
            .map(|name| Task {
                dimension: file.perturbation.clone(),
                level: file.level,
                published: file.published,
                ..Task::new(
                    format!("{suite}/{name}"),
                    suite,
                    &base_suite_of(suite),
                    PathBuf::from("bddl_files").join(suite).join(format!("{name}.bddl")),
                    PathBuf::from("init_files").join(suite).join(format!("{name}.pruned_init.npz")),
                    max_steps(suite),
                )
            })
            .collect()
    }

    /// LIBERO-Plus's tasks (of one suite and name, if given), in its task map's order.
    fn plus_tasks(&self, only: Option<(&str, &str)>) -> Result<Vec<Task>, SuiteError> {
        let data = self.plus_data()?;
        let mut out = Vec::new();
        for (suite, names) in &data.suites {
            for name in names.iter().filter(|n| only.is_none_or(|(s, o)| s == suite && o == *n)) {
                let parsed = plus::Name::parse(name)
                    .map_err(|message| SuiteError::File { file: PathBuf::from("libero_suite_task_map.py"), message })?;
                let layout = parsed
                    .layout(suite, data)
                    .map_err(|message| SuiteError::File { file: PathBuf::from("mounted_panda.py"), message })?;
                out.push(Task {
                    dimension: Some(parsed.dimension().name().to_string()),
                    level: data.level(suite, name),
                    variations: layout.variations,
                    ..Task::new(
                        format!("plus/{suite}/{name}"),
                        "plus",
                        suite,
                        layout.bddl,
                        layout.init_states,
                        max_steps(suite),
                    )
                });
            }
        }
        Ok(out)
    }

    /// LIBERO-PRO 2.0's tasks: a checkout's (`LIBERO_PRO2_ROOT`) or ours.
    fn pro2_tasks(&self) -> Result<Vec<Task>, SuiteError> {
        Ok(crate::task::pro2::tasks(crate::task::pro2::root().as_deref(), |s| self.suite_tasks(s))?)
    }

    pub fn task(&self, id: &str) -> Result<Task, SuiteError> {
        let (suite, rest) = id.split_once('/').ok_or_else(|| SuiteError::UnknownTask(id.to_string()))?;
        if suite == "pro2" {
            if let Some(why) = crate::task::pro2::needs_checkout(id, crate::task::pro2::root().is_some()) {
                return Err(SuiteError::NeedsCheckout(why));
            }
            return self
                .pro2_tasks()?
                .into_iter()
                .find(|t| t.id == id)
                .ok_or_else(|| SuiteError::UnknownTask(id.to_string()));
        }
        if suite == "plus" {
            let (s, name) = rest.split_once('/').ok_or_else(|| SuiteError::UnknownTask(id.to_string()))?;
            return self.plus_tasks(Some((s, name)))?.pop().ok_or_else(|| SuiteError::UnknownTask(id.to_string()));
        }
        if suite == "integral" {
            return self
                .tasks("integral")?
                .into_iter()
                .find(|t| t.id == id)
                .ok_or_else(|| SuiteError::UnknownTask(id.to_string()));
        }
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
        let integral = r.tasks("integral").unwrap();
        assert_eq!(integral.len(), 20);
        assert_eq!(integral.iter().filter(|t| t.embodiment == "ur5e").count(), 10);
        let cam = integral.iter().find(|t| t.category.as_deref() == Some("Camera")).unwrap();
        assert!(!cam.pool.is_empty() && cam.max_steps == 520 && cam.episodes == Some(10));
        assert_eq!(
            r.task("integral/task-plate-stove").unwrap().bddl,
            PathBuf::from("bddl_files/libero_goal_task/put_the_bowl_on_the_stove.bddl")
        );
        assert!(r.task("libero_10/nope").is_err());
    }

    #[test]
    fn libero_language_comes_from_the_file_name() {
        assert_eq!(libero_language("KITCHEN_SCENE3_turn_on_the_stove.bddl"), "turn on the stove");
        assert_eq!(libero_language("KITCHEN_SCENE10_close_the_top_drawer.bddl"), "close the top drawer");
        assert_eq!(libero_language("pick_up_the_black_bowl_on_the_plate.bddl"), "pick up the black bowl on the plate");
        let task = Registry::builtin().task("integral/task-plate-stove").unwrap();
        assert_eq!(task.libero_language("Put the plate on the stove"), "put the bowl on the stove");
    }
}
