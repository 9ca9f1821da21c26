//! Several runs side by side: their category tables, and paired comparisons against the first
//! run where the task × seed × episode grids match, over the episodes both finished.

use std::fmt::Write as _;
use std::path::PathBuf;

use crate::results::report::{self, BOOTSTRAP_REPS, Summary};
use std::collections::HashSet;

use crate::results::run_dir::{EpisodeResult, RunDir, RunDirError, RunSpec};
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
        let theirs: HashSet<(&str, u64, usize)> = other.records.iter().filter(|r| r.finished()).map(|r| (r.task.as_str(), r.seed, r.episode)).collect();
        let shared: Vec<EpisodeResult> = self.records.iter().filter(|r| theirs.contains(&(r.task.as_str(), r.seed, r.episode))).cloned().collect();
        report::cells(&self.spec, &shared)
    }
}

/// The category table (Markdown or LaTeX) and, for every run after the first, a line with its
/// paired difference to the first. `names` relabels the runs (default: each run's policy).
pub fn compare(dirs: &[PathBuf], names: &[String], latex: bool) -> Result<(String, Vec<Summary>), RunDirError> {
    let mut runs = Vec::new();
    for (i, d) in dirs.iter().enumerate() {
        let run = RunDir::new(d);
        let spec = run.spec()?;
        let episodes = run.records(&spec)?;
        let mut summary = report::summarize(&spec, &episodes);
        if let Some(name) = names.get(i) {
            summary.policy = name.clone();
        }
        runs.push(Run { summary, spec, records: episodes });
    }
    let summaries: Vec<Summary> = runs.iter().map(|r| r.summary.clone()).collect();
    let mut out = report::comparison(&summaries, latex);
    let base = &runs[0];
    for run in &runs[1..] {
        let (a, b) = (run.cells_shared_with(base), base.cells_shared_with(run));
        let ids = |s: &RunSpec| s.tasks.iter().map(|t| t.id.clone()).collect::<Vec<_>>();
        let same_grid = ids(&run.spec) == ids(&base.spec) && run.spec.seeds == base.spec.seeds && run.spec.episodes_per_task == base.spec.episodes_per_task;
        if !same_grid || a.iter().flatten().all(Vec::is_empty) {
            let _ = writeln!(out, "\n{} vs {}: different tasks, seeds or episodes; no paired comparison", run.summary.policy, base.summary.policy);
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
