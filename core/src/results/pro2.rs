//! LIBERO-PRO 2.0's tables: its paper's static and runtime leaderboards (six categories, Avg.,
//! Base, Δ; `docs/paper-results.md` of its repository) and success per case id and base suite,
//! for a run of `--suite pro2`, beside its published rows (`assets/pro2-leaderboard.toml`).
//!
//! Its aggregation: an entry is one case on one base suite; a category's score is the mean of
//! its entries' success rates, Avg. the mean of all the table's entries (not of the six
//! categories), Base the nominal (BASE) success, Δ = Avg. − Base.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Deserialize;

use crate::results::summary::Summary;

const LEADERBOARD_TOML: &str = include_str!("../../../assets/pro2-leaderboard.toml");

/// The leaderboards' six categories, in their column order.
pub const CATEGORIES: [&str; 6] = ["condition", "environment", "observation", "execution", "robot", "language"];
const TABLES: [&str; 2] = ["static", "runtime"];

/// A case's table and category in the leaderboards, by the service's ids (its D20 is the
/// paper's D19, its D21 the paper's D20; D19 was deleted).
pub fn category(case: &str) -> Option<(&'static str, &'static str)> {
    let (kind, n) = (case.get(..1)?, case.get(1..)?.parse::<u32>().ok()?);
    let c = match (kind, n) {
        ("S", 1..=5 | 7..=9) | ("D", 1..=6) => "condition",
        ("S", 6 | 10..=14 | 22) | ("D", 7..=9) => "environment",
        ("S", 15 | 16 | 19) | ("D", 10..=13) => "observation",
        ("S", 20) | ("D", 14..=16) => "execution",
        ("S", 17 | 18) | ("D", 17..=20) => "robot",
        ("S", 21) | ("D", 21) => "language",
        _ => return None,
    };
    Some((if kind == "S" { "static" } else { "runtime" }, c))
}

/// One leaderboard row: a run's or a published one, in % (None where it has no entry).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub table: String,
    pub model: String,
    pub cells: [Option<f64>; 6],
    pub average: Option<f64>,
    pub base: Option<f64>,
    /// Avg. − Base; a published row's own (its paper takes it before rounding).
    pub delta: Option<f64>,
}

#[derive(Deserialize)]
struct File {
    row: Vec<Published>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Published {
    table: String,
    model: String,
    cells: BTreeMap<String, f64>,
}

/// The published rows, both tables.
pub fn published() -> Vec<Row> {
    let file: File = toml::from_str(LEADERBOARD_TOML).expect("assets/pro2-leaderboard.toml is valid");
    file.row
        .into_iter()
        .map(|r| Row {
            cells: CATEGORIES.map(|c| r.cells.get(c).copied()),
            average: r.cells.get("average").copied(),
            base: r.cells.get("base").copied(),
            delta: r.cells.get("delta").copied(),
            table: r.table,
            model: r.model,
        })
        .collect()
}

/// A task id's base suite and case (`pro2/SUITE/CASE/TASK`).
fn parts(id: &str) -> Option<(&str, &str)> {
    let mut p = id.strip_prefix("pro2/")?.split('/');
    Some((p.next()?, p.next()?))
}

/// Successes and episodes per (case, base suite) of a run's pro2 tasks.
fn entries(s: &Summary) -> BTreeMap<(String, String), (usize, usize)> {
    let mut out: BTreeMap<(String, String), (usize, usize)> = BTreeMap::new();
    for t in &s.tasks {
        if let Some((suite, case)) = parts(&t.id) {
            let e = out.entry((case.to_string(), suite.to_string())).or_default();
            (e.0, e.1) = (e.0 + t.successes, e.1 + t.episodes);
        }
    }
    out.retain(|_, (_, n)| *n > 0);
    out
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// A run's two leaderboard rows (none if it ran no pro2 task).
pub fn rows(s: &Summary) -> Vec<Row> {
    let entries = entries(s);
    if entries.is_empty() {
        return vec![];
    }
    let rate = |(k, n): &(usize, usize)| 100.0 * *k as f64 / *n as f64;
    let base: Vec<f64> = entries.iter().filter(|((c, _), _)| c == "BASE").map(|(_, e)| rate(e)).collect();
    TABLES
        .iter()
        .map(|table| {
            let of = |cat: Option<&str>| -> Vec<f64> {
                entries
                    .iter()
                    .filter(|((c, _), _)| {
                        category(c).is_some_and(|(t, k)| t == *table && cat.is_none_or(|cat| cat == k))
                    })
                    .map(|(_, e)| rate(e))
                    .collect()
            };
            let (average, base) = (mean(&of(None)), mean(&base));
            Row {
                table: table.to_string(),
                model: s.policy.clone(),
                cells: CATEGORIES.map(|c| mean(&of(Some(c)))),
                average,
                base,
                delta: average.zip(base).map(|(a, b)| a - b),
            }
        })
        .collect()
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.1}"))
}

fn table(out: &mut String, latex: bool, header: &[String], rows: &[Vec<String>]) {
    if latex {
        let esc = |s: &String| s.replace('_', "\\_").replace('%', "\\%");
        let join = |r: &[String]| r.iter().map(esc).collect::<Vec<_>>().join(" & ");
        let _ = writeln!(
            out,
            "\\begin{{tabular}}{{l{}}}\n\\toprule\n{} \\\\\n\\midrule",
            "c".repeat(header.len() - 1),
            join(header)
        );
        rows.iter().for_each(|r| _ = writeln!(out, "{} \\\\", join(r)));
        out.push_str("\\bottomrule\n\\end{tabular}\n\n");
    } else {
        let _ = writeln!(out, "| {} |\n|{}", header.join(" | "), "---|".repeat(header.len()));
        rows.iter().for_each(|r| _ = writeln!(out, "| {} |", r.join(" | ")));
        out.push('\n');
    }
}

/// The leaderboards of `rows`, a static and a runtime table.
fn leaderboards(out: &mut String, rows: &[Row], latex: bool) {
    for t in TABLES {
        let mut header = vec![format!("{} (%)", if t == "static" { "Static" } else { "Runtime" })];
        header.extend(CATEGORIES.iter().map(|c| format!("{}{}", c[..1].to_uppercase(), &c[1..])));
        header.extend(["Avg.", "Base", "Δ"].map(String::from));
        let body: Vec<Vec<String>> = rows
            .iter()
            .filter(|r| r.table == t)
            .map(|r| {
                let mut cells = vec![r.model.clone()];
                cells.extend(r.cells.iter().map(|c| pct(*c)));
                cells.extend([pct(r.average), pct(r.base), r.delta.map_or("–".into(), |d| format!("{d:+.1}"))]);
                cells
            })
            .collect();
        table(out, latex, &header, &body);
    }
}

/// A run's LIBERO-PRO 2.0 tables for `report`: its leaderboard rows and success per case id and
/// base suite; empty for a run of another suite.
pub fn tables(s: &Summary, latex: bool) -> String {
    let entries = entries(s);
    if entries.is_empty() {
        return String::new();
    }
    let mut out = String::new();
    if !latex {
        out.push_str("## LIBERO-PRO 2.0 leaderboards\n\n");
    }
    leaderboards(&mut out, &rows(s), latex);
    if !latex {
        out.push_str("Categories as its paper's: the mean of each case's success per base suite.\n\n## By case id\n\n");
    }
    let mut suites: Vec<&str> = entries.keys().map(|(_, s)| s.as_str()).collect();
    suites.sort();
    suites.dedup();
    let mut header = vec!["Case".to_string(), "Category".to_string()];
    header.extend(suites.iter().map(|s| s.to_string()));
    header.push("All".into());
    let mut cases: Vec<&str> = entries.keys().map(|(c, _)| c.as_str()).collect();
    cases.dedup();
    // BASE, then the static cases, then the dynamic ones, each in id order.
    cases.sort_by_key(|c| (!c.starts_with('B'), !c.starts_with('S'), c.to_string()));
    let cell = |k: usize, n: usize| format!("{:.1} ({k}/{n})", 100.0 * k as f64 / n as f64);
    let body: Vec<Vec<String>> = cases
        .iter()
        .map(|case| {
            let mut r = vec![case.to_string(), category(case).map_or("base", |c| c.1).to_string()];
            let (mut k, mut n) = (0, 0);
            for suite in &suites {
                match entries.get(&(case.to_string(), suite.to_string())) {
                    Some(&(a, b)) => {
                        (k, n) = (k + a, n + b);
                        r.push(cell(a, b));
                    }
                    None => r.push("–".into()),
                }
            }
            r.push(cell(k, n));
            r
        })
        .collect();
    table(&mut out, latex, &header, &body);
    out
}

/// The leaderboards of several runs, with the published rows after them if asked; empty if no
/// run ran a pro2 task.
pub fn compare(runs: &[Summary], with_published: bool, latex: bool) -> String {
    let mut rows: Vec<Row> = runs.iter().flat_map(rows).collect();
    if rows.is_empty() && !with_published {
        return String::new();
    }
    if with_published {
        rows.extend(published());
    }
    let mut out = String::from("\n");
    leaderboards(&mut out, &rows, latex);
    if with_published {
        out.push_str("Published rows: LIBERO-PRO 2.0 paper, tab:static_leaderboard and tab:runtime_leaderboard (its repository's docs/results/paper-leaderboards.json).\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::results::summary::TaskSummary;

    #[test]
    fn every_live_case_has_its_category_and_the_published_rows_read() {
        for c in crate::task::pro2::cases::ours().filter(|c| c.id != "BASE") {
            assert!(category(c.id).is_some(), "{}", c.id);
        }
        assert_eq!(category("D20"), Some(("runtime", "robot")), "the paper's D19");
        assert_eq!(category("D21"), Some(("runtime", "language")), "the paper's D20");
        let p = published();
        assert_eq!(p.len(), 34);
        let pi05 = p.iter().find(|r| r.table == "runtime" && r.model == "π₀.₅").unwrap();
        assert_eq!((pi05.cells[0], pi05.average, pi05.base), (Some(60.5), Some(73.8), Some(93.3)));
    }

    #[test]
    fn a_run_s_rows_average_entries_not_categories() {
        let task = |id: &str, k: usize| TaskSummary {
            successes: k,
            episodes: 10,
            ..TaskSummary::rate_only(id, k as f64 / 10.0)
        };
        let mut s: Summary = serde_json::from_str(r#"{"policy":"p","suite":"pro2","seeds":[0],"episodes_per_task":10,"complete":true,"tasks":[],"categories":{},"overall":{"rate":0,"per_seed":[],"se":0,"ci95":[0,0],"bootstrap95":[0,0],"run_bootstrap95":[0,0],"iqm":0,"iqm_bootstrap95":[0,0]}}"#).unwrap();
        s.tasks = vec![
            task("pro2/libero_goal/BASE/a", 9),
            task("pro2/libero_goal/S01/a", 2),
            task("pro2/libero_goal/S02/a", 4),
            task("pro2/libero_object/S01/b", 6),
            task("pro2/libero_goal/S21/a", 10),
            task("pro2/libero_goal/D08/a", 5),
        ];
        let rows = rows(&s);
        let st = rows.iter().find(|r| r.table == "static").unwrap();
        // Condition: S01 on goal 20%, S02 on goal 40%, S01 on object 60% → 40%.
        assert_eq!(st.cells[0].map(|v| v.round()), Some(40.0));
        assert_eq!(st.cells[5], Some(100.0));
        // Avg.: the four static entries (20, 40, 60, 100), not the two categories (40, 100).
        assert_eq!((st.average.map(|v| v.round()), st.base), (Some(55.0), Some(90.0)));
        let text = tables(&s, false);
        assert!(text.contains("| S01 | condition | 20.0 (2/10) | 60.0 (6/10) | 40.0 (8/20) |"), "{text}");
        assert!(text.contains("| BASE | base |"), "{text}");
        assert!(compare(&[s], true, false).contains("LingBot-VA"));
    }
}
