//! Suite selectors with filters (`plus:camera`, `plus:level=5,libero_goal`, `pro:position`) and
//! stratified samples of large suites (`--sample N --sample-seed S`), the same for the same
//! arguments.
//!
//! A filter is a comma-separated list of words. Words of one kind widen (`camera,robot`: either
//! dimension), kinds narrow (`camera,level=5`: both). The kinds:
//! - a dimension word: any word of a task's category or dimension (`camera` for `Camera Viewpoints`, `noise`
//!   for `Sensor Noise`, `position` for LIBERO-PRO's `Position` and `Position shift`), or an
//!   alias (`language` and `lan` for LIBERO-PRO's `Semantic`, `swap` for its `Position`);
//! - `level=N`: LIBERO-Plus's difficulty level N (1–5), or a LIBERO-PRO position shift of N/10;
//! - a LIBERO suite name (`libero_goal`, ...): the tasks of that base suite;
//! - `published` / `extra`: LIBERO-PRO suites its paper reports, or the others.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand::seq::SliceRandom;

use crate::task::suite::{Registry, SuiteError, Task};

const BASE_SUITES: [&str; 5] = ["libero_spatial", "libero_object", "libero_goal", "libero_10", "libero_90"];
/// Words that name one LIBERO-PRO perturbation exactly.
const ALIASES: [(&str, &str); 3] = [("language", "Semantic"), ("lan", "Semantic"), ("swap", "Position")];

#[derive(Debug, thiserror::Error)]
pub enum SelectError {
    #[error(transparent)]
    Suite(#[from] SuiteError),
    #[error("suite '{suite}': unknown filter '{word}' (this suite's filter words: {known})")]
    Filter { suite: String, word: String, known: String },
    #[error("suite '{suite}': {word}: LIBERO-Plus's levels run 1-5 (level=1 ... level=5)")]
    Level { suite: String, word: String },
    #[error("suite '{0}': the filter selects no task")]
    Empty(String),
    #[error("--sample must be at least 1")]
    Sample,
    #[error("unknown task '{id}' in suite '{suite}'")]
    NotInSuite { id: String, suite: String },
}

/// Task `id`, looked up in `suite` (a selector or suite file) if given, else in every built-in
/// suite.
pub fn find(registry: &Registry, id: &str, suite: Option<&str>) -> Result<Task, SelectError> {
    match suite {
        Some(s) => select(registry, s)?
            .into_iter()
            .find(|t| t.id == id)
            .ok_or_else(|| SelectError::NotInSuite { id: id.to_string(), suite: s.to_string() }),
        None => Ok(registry.task(id)?),
    }
}

fn words(dimension: &str) -> impl Iterator<Item = String> + '_ {
    // LIBERO-PRO 2.0's mechanisms join words with `_` and `+` (`action_timing+observation_timing`).
    dimension
        .split(|c: char| c.is_whitespace() || c == '_' || c == '+')
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
}

fn dimension_matches(word: &str, dimension: &str) -> bool {
    ALIASES.iter().any(|(a, d)| *a == word && *d == dimension)
        || dimension.eq_ignore_ascii_case(word)
        || words(dimension).any(|w| w == word)
}

/// What a dimension word can name in a task: its LIBERO-INTEGRAL category (a LIBERO-PRO 2.0
/// task's case kind), its dimension (mechanism) and a LIBERO-PRO 2.0 task's case id.
fn kinds(t: &Task) -> impl Iterator<Item = &str> {
    t.category.as_deref().into_iter().chain(t.dimension.as_deref()).chain(t.case.as_ref().map(|c| c.case_id.as_str()))
}

/// The tasks `selector` (`SUITE` or `SUITE:FILTER,...`) names, in the suite's order.
pub fn select(registry: &Registry, selector: &str) -> Result<Vec<Task>, SelectError> {
    let (suite, filter) = match selector.split_once(':') {
        Some((s, f)) if !s.ends_with(".toml") => (s, Some(f)),
        _ => (selector, None),
    };
    let tasks = registry.tasks(suite)?;
    let Some(filter) = filter else { return Ok(tasks) };
    let (mut dims, mut levels, mut bases, mut published): (Vec<&str>, Vec<u8>, Vec<&str>, Vec<bool>) =
        Default::default();
    let known = || {
        let mut all: Vec<String> = tasks.iter().flat_map(kinds).flat_map(|d| words(d).collect::<Vec<_>>()).collect();
        all.extend(["level=N", "published", "extra"].map(String::from));
        all.extend(BASE_SUITES.map(String::from));
        all.sort();
        all.dedup();
        all.join(", ")
    };
    for word in filter.split(',').map(str::trim).filter(|w| !w.is_empty()) {
        let unknown = || SelectError::Filter { suite: suite.to_string(), word: word.to_string(), known: known() };
        if let Some(n) = word.strip_prefix("level=") {
            let level = SelectError::Level { suite: suite.to_string(), word: word.to_string() };
            levels.push(n.parse().ok().filter(|n| (1..=5).contains(n)).ok_or(level)?);
        } else if BASE_SUITES.contains(&word) {
            bases.push(word);
        } else if word == "published" || word == "extra" {
            published.push(word == "published");
        } else if tasks.iter().any(|t| kinds(t).any(|d| dimension_matches(word, d))) {
            dims.push(word);
        } else {
            return Err(unknown());
        }
    }
    let keep = |t: &Task| {
        (dims.is_empty() || dims.iter().any(|w| kinds(t).any(|d| dimension_matches(w, d))))
            && (levels.is_empty() || t.level.is_some_and(|l| levels.contains(&l)))
            && (bases.is_empty() || bases.contains(&t.base_suite.as_str()))
            && (published.is_empty() || t.published.is_some_and(|p| published.contains(&p)))
    };
    let kept: Vec<Task> = tasks.into_iter().filter(keep).collect();
    if kept.is_empty() {
        return Err(SelectError::Empty(selector.to_string()));
    }
    Ok(kept)
}

/// FNV-1a, a hash that stays the same across Rust releases (samples must be reproducible).
fn fnv(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

/// `n` of `tasks`, stratified by base suite × dimension × level: each stratum gets its share of
/// `n` by largest remainder (ties to the earlier stratum), its members drawn by a stream seeded
/// from `seed` and the stratum; the result keeps the suite's order.
pub fn sample(tasks: Vec<Task>, n: usize, seed: u64) -> Result<Vec<Task>, SelectError> {
    if n == 0 {
        return Err(SelectError::Sample);
    }
    if n >= tasks.len() {
        return Ok(tasks);
    }
    let mut strata: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, t) in tasks.iter().enumerate() {
        let key = format!("{}|{}|{}", t.base_suite, t.dimension.as_deref().unwrap_or("-"), t.level.map_or(0, |l| l));
        strata.entry(key).or_default().push(i);
    }
    let total = tasks.len();
    let mut quotas: Vec<(usize, f64, &String)> = strata
        .iter()
        .map(|(k, m)| (m.len() * n / total, (m.len() * n) as f64 / total as f64 - (m.len() * n / total) as f64, k))
        .collect();
    let mut left = n - quotas.iter().map(|q| q.0).sum::<usize>();
    let mut order: Vec<usize> = (0..quotas.len()).collect();
    order.sort_by(|&a, &b| quotas[b].1.total_cmp(&quotas[a].1).then(a.cmp(&b)));
    for i in order {
        if left == 0 {
            break;
        }
        quotas[i].0 += 1;
        left -= 1;
    }
    let mut chosen = vec![false; total];
    for (quota, _, key) in quotas {
        let mut members = strata[key].clone();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ fnv(key));
        members.shuffle(&mut rng);
        for i in members.into_iter().take(quota) {
            chosen[i] = true;
        }
    }
    Ok(tasks.into_iter().zip(chosen).filter_map(|(t, c)| c.then_some(t)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(id: &str, base: &str, dim: &str, level: u8) -> Task {
        let mut t = Registry::builtin().task("libero_goal/turn_on_the_stove").unwrap();
        t.id = id.into();
        t.base_suite = base.into();
        t.dimension = Some(dim.into());
        t.level = Some(level);
        t
    }

    #[test]
    fn filters_narrow_across_kinds_and_widen_within() {
        let r = Registry::builtin();
        let swap = select(&r, "pro:swap").unwrap();
        assert_eq!(swap.len(), 40);
        assert!(swap.iter().all(|t| t.dimension.as_deref() == Some("Position")));
        let position = select(&r, "pro:position").unwrap();
        assert_eq!(position.len(), 40 + 100, "swaps and the ten position-shift suites");
        assert_eq!(select(&r, "pro:position,level=3").unwrap().len(), 20);
        assert_eq!(select(&r, "pro:language,libero_goal").unwrap().len(), 10);
        assert_eq!(select(&r, "pro:object,task,libero_10").unwrap().len(), 20);
        assert!(select(&r, "pro:published").unwrap().iter().all(|t| t.published == Some(true)));
        assert_eq!(select(&r, "integral:ur5").unwrap().len(), 10);
        let err = select(&r, "pro:cameraa").unwrap_err().to_string();
        assert!(
            err.contains("unknown filter 'cameraa'") && err.contains("distractor") && err.contains("level=N"),
            "{err}"
        );
        for word in ["level=9", "level=0", "level=x"] {
            let err = select(&r, &format!("pro:{word}")).unwrap_err().to_string();
            assert!(err.contains(&format!("{word}: LIBERO-Plus's levels run 1-5")), "{err}");
        }
        assert!(matches!(select(&r, "pro:trigger,libero_goal"), Err(SelectError::Empty(_))));
    }

    #[test]
    fn samples_are_stratified_and_reproducible() {
        let mut tasks = Vec::new();
        for i in 0..60 {
            tasks.push(task(&format!("a{i}"), "libero_goal", "Camera Viewpoints", 5));
        }
        for i in 0..30 {
            tasks.push(task(&format!("b{i}"), "libero_10", "Sensor Noise", 1 + (i % 3) as u8));
        }
        let ids = |v: Vec<Task>| v.into_iter().map(|t| t.id).collect::<Vec<_>>();
        let a = ids(sample(tasks.clone(), 9, 7).unwrap());
        assert_eq!(a, ids(sample(tasks.clone(), 9, 7).unwrap()));
        assert_ne!(a, ids(sample(tasks.clone(), 9, 8).unwrap()));
        assert_eq!(a.iter().filter(|i| i.starts_with('a')).count(), 6, "{a:?}");
        assert_eq!(a.len(), 9);
        assert_eq!(sample(tasks.clone(), 500, 0).unwrap().len(), 90);
        assert!(sample(tasks, 0, 0).is_err());
    }
}
