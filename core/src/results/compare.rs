//! Several runs side by side: their category tables, and paired comparisons against the first
//! run where the task × seed × episode grids match, over the episodes both finished.

use std::fmt::Write as _;
use std::path::PathBuf;

use crate::results::reference;
use crate::results::report;
use crate::results::summary::{self, BOOTSTRAP_REPS, Summary};
use std::collections::HashSet;

use crate::results::records::{EpisodeResult, RunSpec};
use crate::results::run_dir::{RunDir, RunDirError};
use crate::results::stats::{self, Cells};

/// One run read for comparison.
struct Run {
    summary: Summary,
    spec: RunSpec,
    records: Vec<EpisodeResult>,
}

impl Run {
    /// The run's outcomes on the episodes (task, seed, episode) that `other` finished too, so
    /// a paired comparison pairs each episode with itself.
    fn cells_shared_with(&self, other: &Run) -> Cells {
        let theirs: HashSet<(&str, u64, usize)> =
            other.records.iter().filter(|r| r.finished()).map(|r| (r.task.as_str(), r.seed, r.episode)).collect();
        let shared: Vec<EpisodeResult> =
            self.records.iter().filter(|r| theirs.contains(&(r.task.as_str(), r.seed, r.episode))).cloned().collect();
        summary::cells(&self.spec, &shared)
    }
}

/// Which published rows to show beside the runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum References {
    None,
    /// Those of the benchmark the first run belongs to.
    Paper,
    /// Those of `integral` (the TrAct paper), `plus`, `pro` or `pro2`.
    Of(&'static str),
}

/// The category table (Markdown or LaTeX) with any published rows, per-task rates where the
/// published rows have them, and, for every run after the first, a line with its paired
/// difference to the first. `names` relabels the runs (default: each run's policy).
pub fn compare(
    dirs: &[PathBuf],
    names: &[String],
    latex: bool,
    refs: References,
) -> Result<(String, Vec<Summary>), RunDirError> {
    let mut runs = Vec::new();
    for (i, d) in dirs.iter().enumerate() {
        let run = RunDir::new(d);
        let spec = run.spec()?;
        let episodes = run.records(&spec)?;
        let mut summary = summary::summarize(&spec, &episodes);
        summary.fingerprint = run.fingerprint()?;
        if let Some(name) = names.get(i) {
            summary.policy = name.clone();
        }
        runs.push(Run { summary, spec, records: episodes });
    }
    let benchmark = match refs {
        References::None => None,
        References::Paper => reference::benchmark_of(&runs[0].spec.suite),
        References::Of(b) => Some(b),
    };
    // LIBERO-PRO 2.0's published rows are leaderboard rows of their own layout.
    let pro2 = benchmark == Some("pro2");
    let benchmark = benchmark.filter(|b| *b != "pro2");
    let published: Vec<Summary> =
        benchmark.map(reference::references).unwrap_or_default().iter().map(|r| r.summary()).collect();
    let mut summaries: Vec<Summary> = runs.iter().map(|r| r.summary.clone()).collect();
    summaries.extend(published.iter().cloned());
    let mut out = report::comparison(&summaries, latex);
    if let Some(b) = benchmark {
        let sources: Vec<String> = reference::references(b)
            .into_iter()
            .map(|r| r.source)
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        let _ = writeln!(
            out,
            "\nPublished rows: {}.",
            if sources.is_empty() { "none for this benchmark".into() } else { sources.join("; ") }
        );
    }
    if published.iter().any(|p| !p.tasks.is_empty()) {
        out.push_str(&per_task(&summaries));
    }
    out.push_str(&crate::results::breakdown::compare_suites(&summaries, latex));
    out.push_str(&crate::results::pro2::compare(&summaries, pro2, latex));
    let base = &runs[0];
    for run in &runs[1..] {
        let (a, b) = (run.cells_shared_with(base), base.cells_shared_with(run));
        let ids = |s: &RunSpec| s.tasks.iter().map(|t| t.id.clone()).collect::<Vec<_>>();
        let same_grid = ids(&run.spec) == ids(&base.spec)
            && run.spec.seeds == base.spec.seeds
            && run.spec.episodes_per_task == base.spec.episodes_per_task;
        if !same_grid || a.iter().flatten().all(Vec::is_empty) {
            let _ = writeln!(
                out,
                "\n{} vs {}: different tasks, seeds or episodes; no paired comparison",
                run.summary.policy, base.summary.policy
            );
            continue;
        }
        let p = stats::paired(&a, &b, BOOTSTRAP_REPS, 0);
        let _ = writeln!(
            out,
            "\n{} − {}: {:+.1} points, paired bootstrap 95% [{:+.1}, {:+.1}], probability of improvement {:.2}",
            run.summary.policy,
            base.summary.policy,
            100.0 * p.difference,
            100.0 * p.ci95[0],
            100.0 * p.ci95[1],
            p.probability_of_improvement
        );
    }
    Ok((out, summaries))
}

/// Each task's rate in every run and published row that has it (Markdown).
fn per_task(rows: &[Summary]) -> String {
    let mut ids: Vec<&str> = Vec::new();
    for r in rows {
        for t in &r.tasks {
            if !ids.contains(&t.id.as_str()) {
                ids.push(&t.id);
            }
        }
    }
    let mut out = format!(
        "\n| Task | {} |\n|---|{}\n",
        rows.iter().map(|r| r.policy.as_str()).collect::<Vec<_>>().join(" | "),
        "---|".repeat(rows.len())
    );
    for id in ids {
        let cells: Vec<String> = rows
            .iter()
            .map(|r| r.tasks.iter().find(|t| t.id == id).map_or("–".into(), |t| format!("{:.1}", 100.0 * t.rate)))
            .collect();
        let _ = writeln!(out, "| {id} | {} |", cells.join(" | "));
    }
    out
}
