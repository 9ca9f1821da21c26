//! The tables the variant benchmarks' papers print: columns in their order (LIBERO-INTEGRAL's
//! Swap, Object, Task, Camera, RobotInit, Cross-Emb.; LIBERO-PRO's Obj, Pos, Sem, Task, Env;
//! LIBERO-Plus's Camera, Robot, Language, Light, Background, Noise, Layout), success per
//! dimension and difficulty level (LIBERO-Plus) and per base suite and perturbation (LIBERO-PRO).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::results::report::{CategorySummary, Summary, TaskSummary};

/// Category and dimension names in the order the papers' tables put them; others follow,
/// sorted.
const ORDER: [&str; 19] = [
    "Swap",
    "Object",
    "Position",
    "Semantic",
    "Task",
    "Environment",
    "Camera",
    "RobotInit",
    "UR5",
    "Camera Viewpoints",
    "Robot Initial States",
    "Language Instructions",
    "Light Conditions",
    "Background Textures",
    "Sensor Noise",
    "Objects Layout",
    "Position shift",
    "Distractor",
    "Trigger",
];

/// `names` in table order.
pub fn order<'a>(names: impl IntoIterator<Item = &'a String>) -> Vec<String> {
    let mut v: Vec<String> = names.into_iter().cloned().collect();
    v.sort_by_key(|n| (ORDER.iter().position(|o| o == n).unwrap_or(ORDER.len()), n.clone()));
    v.dedup();
    v
}

/// A column's header as the papers print it.
pub fn label(name: &str) -> &str {
    match name {
        "UR5" => "Cross-Emb.",
        "Camera Viewpoints" => "Camera",
        "Robot Initial States" => "Robot",
        "Language Instructions" => "Language",
        "Light Conditions" => "Light",
        "Background Textures" => "Background",
        "Sensor Noise" => "Noise",
        "Objects Layout" => "Layout",
        other => other,
    }
}

type Table = BTreeMap<String, BTreeMap<String, CategorySummary>>;

/// Success by dimension × level (`L1` … `L5`), and by base suite × dimension, for tasks that have
/// a dimension but no LIBERO-INTEGRAL category; `summarize` turns a group of tasks into a cell.
pub fn group(tasks: &[TaskSummary], summarize: &dyn Fn(&[&TaskSummary]) -> CategorySummary) -> (Table, Table) {
    let variants: Vec<&TaskSummary> = tasks.iter().filter(|t| t.dimension.is_some() && t.dimension.as_deref() == Some(t.category.as_str())).collect();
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

fn pct(c: Option<&CategorySummary>) -> String {
    c.map_or("–".into(), |c| format!("{:.1} ({}/{})", 100.0 * c.rate, c.successes, c.episodes))
}

/// The level and base-suite tables of `s`, if it has them.
pub fn markdown(s: &Summary) -> String {
    let mut out = String::new();
    if !s.by_level.is_empty() {
        let _ = writeln!(out, "## By dimension and level\n");
        let _ = writeln!(out, "| Dimension | L1 | L2 | L3 | L4 | L5 |\n|---|---|---|---|---|---|");
        for dim in order(s.by_level.keys()) {
            let row = &s.by_level[&dim];
            let cells: Vec<String> = (1..=5).map(|l| pct(row.get(&format!("L{l}")))).collect();
            let _ = writeln!(out, "| {} | {} |", label(&dim), cells.join(" | "));
        }
        let _ = writeln!(out, "\nSuccess rate in % (successes/episodes); levels are LIBERO-Plus's difficulty labels (LIBERO-PRO position shifts: the shift × 10).\n");
    }
    if !s.by_base_suite.is_empty() {
        let dims = order(s.by_base_suite.values().flat_map(|r| r.keys()));
        let _ = writeln!(out, "## By base suite\n");
        let _ = writeln!(out, "| Suite | {} | All |\n|---|{}---|", dims.iter().map(|d| label(d)).collect::<Vec<_>>().join(" | "), "---|".repeat(dims.len()));
        for (suite, row) in &s.by_base_suite {
            let cells: Vec<String> = dims.iter().map(|d| pct(row.get(d))).collect();
            let (k, n) = row.values().fold((0, 0), |(k, n), c| (k + c.successes, n + c.episodes));
            let all = if n == 0 { "–".into() } else { format!("{:.1}", 100.0 * k as f64 / n as f64) };
            let _ = writeln!(out, "| {suite} | {} | {all} |", cells.join(" | "));
        }
        let _ = writeln!(out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_follow_the_papers() {
        let names: Vec<String> = ["UR5", "Camera", "Swap", "Task", "RobotInit", "Object"].map(String::from).to_vec();
        assert_eq!(order(&names), ["Swap", "Object", "Task", "Camera", "RobotInit", "UR5"]);
        let plus: Vec<String> = ["Sensor Noise", "Objects Layout", "Camera Viewpoints", "Robot Initial States"].map(String::from).to_vec();
        assert_eq!(order(&plus).iter().map(|n| label(n)).collect::<Vec<_>>(), ["Camera", "Robot", "Noise", "Layout"]);
        let pro: Vec<String> = ["Task", "Distractor", "Semantic", "Position", "Object"].map(String::from).to_vec();
        assert_eq!(order(&pro), ["Object", "Position", "Semantic", "Task", "Distractor"]);
    }
}
