//! The tables the variant benchmarks' papers print: columns in their order (LIBERO-INTEGRAL's
//! Swap, Object, Task, Camera, RobotInit, Cross-Emb.; LIBERO-PRO's Obj, Pos, Sem, Task, Env;
//! LIBERO-Plus's Camera, Robot, Language, Light, Background, Noise, Layout), success per
//! dimension and difficulty level (LIBERO-Plus) and per base suite and perturbation (LIBERO-PRO);
//! LIBERO-PRO 2.0's leaderboards and cases are [`crate::results::pro2`]'s.

use std::fmt::Write as _;

use crate::results::summary::{CategorySummary, Summary};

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

fn pct(c: Option<&CategorySummary>, counts: bool) -> String {
    match c {
        None => "–".into(),
        Some(c) if counts && c.episodes > 0 => format!("{:.1} ({}/{})", 100.0 * c.rate, c.successes, c.episodes),
        Some(c) => format!("{:.1}", 100.0 * c.rate),
    }
}

/// A table as Markdown or LaTeX (booktabs).
fn write_table(out: &mut String, latex: bool, header: &[String], rows: &[Vec<String>]) {
    if latex {
        let esc = |s: &String| s.replace('_', "\\_").replace('%', "\\%");
        let _ = writeln!(
            out,
            "\\begin{{tabular}}{{l{}}}\n\\toprule\n{} \\\\\n\\midrule",
            "c".repeat(header.len() - 1),
            header.iter().map(esc).collect::<Vec<_>>().join(" & ")
        );
        for r in rows {
            let _ = writeln!(out, "{} \\\\", r.iter().map(esc).collect::<Vec<_>>().join(" & "));
        }
        out.push_str("\\bottomrule\n\\end{tabular}\n\n");
    } else {
        let _ = writeln!(out, "| {} |\n|{}", header.join(" | "), "---|".repeat(header.len()));
        for r in rows {
            let _ = writeln!(out, "| {} |", r.join(" | "));
        }
        out.push('\n');
    }
}

/// The level table of `s`: one row per dimension, L1–L5.
fn level_rows(s: &Summary) -> Vec<Vec<String>> {
    order(s.by_level.keys())
        .iter()
        .map(|dim| {
            let row = &s.by_level[dim];
            std::iter::once(label(dim).to_string())
                .chain((1..=5).map(|l| pct(row.get(&format!("L{l}")), true)))
                .collect()
        })
        .collect()
}

/// The base-suite table of `runs`: one row per base suite and run, one column per dimension.
fn suite_table(runs: &[Summary]) -> (Vec<String>, Vec<Vec<String>>) {
    let dims = order(runs.iter().flat_map(|s| s.by_base_suite.values().flat_map(|r| r.keys())));
    let mut suites: Vec<&String> = runs.iter().flat_map(|s| s.by_base_suite.keys()).collect();
    suites.sort();
    suites.dedup();
    let several = runs.len() > 1;
    let mut header = vec!["Suite".to_string()];
    if several {
        header.push("Policy".into());
    }
    header.extend(dims.iter().map(|d| label(d).to_string()));
    let mut rows = Vec::new();
    for suite in suites {
        for s in runs.iter().filter(|s| s.by_base_suite.contains_key(suite)) {
            let row = &s.by_base_suite[suite];
            let mut r = vec![suite.clone()];
            if several {
                r.push(s.policy.clone());
            }
            r.extend(dims.iter().map(|d| pct(row.get(d), !several)));
            rows.push(r);
        }
    }
    (header, rows)
}

/// The level and base-suite tables of `s`, if it has them.
pub fn tables(s: &Summary, latex: bool) -> String {
    let mut out = String::new();
    if !s.by_level.is_empty() {
        if !latex {
            let _ = writeln!(out, "## By dimension and level\n");
        }
        let header: Vec<String> = ["Dimension", "L1", "L2", "L3", "L4", "L5"].map(String::from).to_vec();
        write_table(&mut out, latex, &header, &level_rows(s));
        if !latex {
            let _ = writeln!(
                out,
                "Success rate in % (successes/episodes); levels are LIBERO-Plus's difficulty labels (LIBERO-PRO position shifts: the shift × 10).\n"
            );
        }
    }
    if !s.by_base_suite.is_empty() {
        if !latex {
            let _ = writeln!(out, "## By base suite\n");
        }
        let (header, rows) = suite_table(std::slice::from_ref(s));
        write_table(&mut out, latex, &header, &rows);
    }
    out.push_str(&crate::results::pro2::tables(s, latex));
    out
}

/// The base-suite table of several runs and published rows (LIBERO-PRO's layout), if any has one.
pub fn compare_suites(runs: &[Summary], latex: bool) -> String {
    if runs.iter().all(|s| s.by_base_suite.is_empty()) {
        return String::new();
    }
    let (header, rows) = suite_table(runs);
    let mut out = String::from("\n");
    write_table(&mut out, latex, &header, &rows);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_follow_the_papers() {
        let names: Vec<String> = ["UR5", "Camera", "Swap", "Task", "RobotInit", "Object"].map(String::from).to_vec();
        assert_eq!(order(&names), ["Swap", "Object", "Task", "Camera", "RobotInit", "UR5"]);
        let plus: Vec<String> =
            ["Sensor Noise", "Objects Layout", "Camera Viewpoints", "Robot Initial States"].map(String::from).to_vec();
        assert_eq!(order(&plus).iter().map(|n| label(n)).collect::<Vec<_>>(), ["Camera", "Robot", "Noise", "Layout"]);
        let pro: Vec<String> = ["Task", "Distractor", "Semantic", "Position", "Object"].map(String::from).to_vec();
        assert_eq!(order(&pro), ["Object", "Position", "Semantic", "Task", "Distractor"]);
    }
}
