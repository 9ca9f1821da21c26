//! Results → statistics → tables. Everything here is derived from `run.json` and
//! `episodes.jsonl` alone, so `report DIR` can rebuild it at any time.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::results::run_dir::{EpisodeResult, RunDir, RunDirError, RunSpec, TaskEntry};
use crate::results::breakdown;
use crate::results::fingerprint::Fingerprint;
use crate::results::prediction::{self, PredictionSummary};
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

fn mean_of(values: impl Iterator<Item = f64>) -> Option<f64> {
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
                .map(|&s| (0..spec.episodes_per_task).filter_map(|e| by_key.get(&(t.id.as_str(), s, e)).copied()).collect())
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
    let category_of = |t: &TaskEntry| t.category.clone().or_else(|| t.dimension.clone()).unwrap_or_else(|| t.id.split('/').next().unwrap_or("").to_string());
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
            per_seed: seeds.iter().map(|c| if c.is_empty() { f64::NAN } else { rate(c.iter().filter(|s| **s).count(), c.len()) }).collect(),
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
        CategorySummary { rate: rate(k, n), successes: k, episodes: n, wilson95: stats::wilson(k, n), per_seed, se: s.se }
    };
    let categories = categories.into_iter().map(|(name, members)| (name, group(&members))).collect();
    let (by_level, by_base_suite) = breakdown::group(&tasks, &group);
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

fn pct(v: f64) -> String {
    if v.is_nan() { "–".into() } else { format!("{:.1}", 100.0 * v) }
}

fn interval(i: [f64; 2]) -> String {
    format!("[{}, {}]", pct(i[0]), pct(i[1]))
}

/// The per-task and per-category tables, laid out like the paper's.
pub fn markdown(s: &Summary) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# {} on {}\n", s.policy, s.suite);
    let _ = writeln!(
        out,
        "{} seeds ({}), {} episodes per task.{}\n",
        s.seeds.len(),
        s.seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
        s.episodes_per_task,
        if s.complete { "" } else { " **Incomplete run: some episodes are missing.**" }
    );
    let _ = writeln!(out, "## By category\n");
    let names = breakdown::order(s.categories.keys());
    let _ = writeln!(out, "| Policy | {} | Overall |", names.iter().map(|n| breakdown::label(n)).collect::<Vec<_>>().join(" | "));
    let _ = writeln!(out, "|---|{}---|", "---|".repeat(names.len()));
    let cells: Vec<String> = names.iter().map(|n| &s.categories[n]).map(|c| if s.seeds.len() > 1 { format!("{} ± {}", pct(c.rate), pct(c.se)) } else { pct(c.rate) }).collect();
    let overall = if s.seeds.len() > 1 { format!("{} ± {}", pct(s.overall.rate), pct(s.overall.se)) } else { pct(s.overall.rate) };
    let _ = writeln!(out, "| {} | {} | {} |\n", s.policy, cells.join(" | "), overall);
    let _ = writeln!(out, "Success rate in %, mean ± standard error across seeds.\n");
    let _ = writeln!(
        out,
        "Overall: t 95% interval {} across seeds; episode bootstrap 95% interval {} (episodes resampled within task × seed); rliable's run bootstrap {} (seeds resampled within tasks); IQM {} {}.\n",
        interval(s.overall.ci95),
        interval(s.overall.bootstrap95),
        interval(s.overall.run_bootstrap95),
        pct(s.overall.iqm),
        interval(s.overall.iqm_bootstrap95)
    );
    if !s.complete {
        let _ = writeln!(out, "Seeds and tasks with no episodes are left out of the means, not counted as 0.\n");
    }
    if s.tasks.iter().any(|t| t.track_error.is_some()) {
        let e = mean_of(s.tasks.iter().filter_map(|t| t.track_error)).unwrap_or(f64::NAN);
        let d = mean_of(s.tasks.iter().filter_map(|t| t.track_delta_avg)).unwrap_or(f64::NAN);
        let _ = writeln!(out, "Predicted tracks: mean error {e:.2} px, TAP-Vid δ_avg {}.\n", pct(d));
    }
    if !s.errors_by_kind.is_empty() {
        let kinds: Vec<String> = s.errors_by_kind.iter().map(|(k, n)| format!("{k} {n}")).collect();
        let _ = writeln!(out, "Episodes that ended in an error, by kind: {}.\n", kinds.join(", "));
    }
    if let (Some(all), Some(server)) = (s.seconds_per_episode, s.server_seconds_per_episode) {
        let _ = writeln!(out, "Time per episode: {all:.1} s, of which the policy server inferred {server:.1} s (its `server_timing`).\n");
    }
    let not_run: usize = s.tasks.iter().map(|t| t.not_run).sum();
    if not_run > 0 {
        let what = if not_run == 1 { "1 episode was".to_string() } else { format!("{not_run} episodes were") };
        let _ = writeln!(out, "**{what} not run** (the infrastructure failed: see the kinds above); left out of every rate; `eval --resume` runs them.\n");
    }
    out.push_str(&breakdown::tables(s, false));
    if let Some(p) = &s.world_model {
        // The row is the world model's, as `select:`'s `world_model=` names it.
        let name = s.policy.split(',').find_map(|f| f.strip_prefix("world_model=")).unwrap_or(&s.policy);
        out.push_str(&prediction::markdown(name, p));
    }
    let _ = writeln!(out, "## By task\n");
    let _ = writeln!(out, "| Task | Category | Embodiment | Successes | Rate | Wilson 95% | Per seed | Errors | Not run |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|");
    for t in &s.tasks {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {}/{} | {} | {} | {} | {} | {} |",
            t.id,
            t.category,
            t.embodiment,
            t.successes,
            t.episodes,
            pct(t.rate),
            interval(t.wilson95),
            t.per_seed.iter().map(|v| pct(*v)).collect::<Vec<_>>().join(" / "),
            t.errors,
            t.not_run
        );
    }
    if let Some(f) = &s.fingerprint {
        let _ = write!(out, "\n## Protocol fingerprint\n\n{}", f.markdown());
    }
    out
}

pub fn csv(s: &Summary) -> String {
    let mut out = String::from("task,category,embodiment,successes,episodes,rate,wilson_lo,wilson_hi,errors,not_run,base_suite,dimension,level\n");
    for t in &s.tasks {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{:.6},{:.6},{:.6},{},{},{},{},{}",
            t.id,
            t.category,
            t.embodiment,
            t.successes,
            t.episodes,
            t.rate,
            t.wilson95[0],
            t.wilson95[1],
            t.errors,
            t.not_run,
            t.base_suite.as_deref().unwrap_or(""),
            t.dimension.as_deref().unwrap_or(""),
            t.level.map_or(String::new(), |l| l.to_string())
        );
    }
    out
}

fn latex_escape(s: &str) -> String {
    s.replace('\\', "\\textbackslash{}").replace('_', "\\_").replace('%', "\\%").replace('&', "\\&").replace('#', "\\#")
}

/// A category table (one row per run, best value per column in bold), as LaTeX or Markdown.
pub fn comparison(runs: &[Summary], latex: bool) -> String {
    let names = breakdown::order(runs.iter().flat_map(|s| s.categories.keys()));
    let value = |s: &Summary, name: &str| s.categories.get(name).map(|c| (c.rate, c.se));
    let best: Vec<f64> = names.iter().map(|n| runs.iter().filter_map(|s| value(s, n).map(|v| v.0)).fold(f64::NEG_INFINITY, f64::max)).collect();
    let best_overall = runs.iter().map(|s| s.overall.rate).fold(f64::NEG_INFINITY, f64::max);
    let fmt = |v: Option<(f64, f64)>, best: f64, seeds: usize| -> String {
        let Some((r, se)) = v else { return "–".into() };
        let text = if seeds > 1 && !se.is_nan() { format!("{} ± {}", pct(r), pct(se)) } else { pct(r) };
        match (runs.len() > 1 && r == best, latex) {
            (true, true) => format!("\\textbf{{{text}}}"),
            (true, false) => format!("**{text}**"),
            _ => text,
        }
        .replace('±', if latex { "$\\pm$" } else { "±" })
    };
    let mut out = String::new();
    if latex {
        let _ = writeln!(out, "\\begin{{tabular}}{{l{}c}}\n\\toprule", "c".repeat(names.len()));
        let _ = writeln!(out, "Policy & {} & Overall \\\\\n\\midrule", names.iter().map(|n| latex_escape(breakdown::label(n))).collect::<Vec<_>>().join(" & "));
    } else {
        let _ = writeln!(out, "| Policy | {} | Overall |", names.iter().map(|n| breakdown::label(n)).collect::<Vec<_>>().join(" | "));
        let _ = writeln!(out, "|---|{}---|", "---|".repeat(names.len()));
    }
    for s in runs {
        let cols: Vec<String> = names.iter().zip(&best).map(|(n, b)| fmt(value(s, n), *b, s.seeds.len())).collect();
        let overall = fmt(Some((s.overall.rate, s.overall.se)), best_overall, s.seeds.len());
        if latex {
            let _ = writeln!(out, "{} & {} & {} \\\\", latex_escape(&s.policy), cols.join(" & "), overall);
        } else {
            let _ = writeln!(out, "| {} | {} | {} |", s.policy, cols.join(" | "), overall);
        }
    }
    if latex {
        out.push_str("\\bottomrule\n\\end{tabular}\n");
    }
    out
}

/// A bar chart of success by category with Wilson 95% whiskers, one bar group per run.
pub fn svg_chart(runs: &[Summary]) -> String {
    let mut names = breakdown::order(runs.iter().flat_map(|s| s.categories.keys()));
    names.push("Overall".into());
    const COLORS: [&str; 6] = ["#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3", "#937860"];
    let (w, h, left, bottom, top) = (120.0 * names.len() as f64 + 80.0, 360.0, 60.0, 60.0, 40.0);
    let plot_h = h - bottom - top;
    let y = |v: f64| top + plot_h * (1.0 - v.clamp(0.0, 1.0));
    let mut out = format!("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n");
    let _ = writeln!(out, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
    for tick in 0..=5 {
        let v = tick as f64 / 5.0;
        let _ = writeln!(out, "<line x1=\"{left}\" x2=\"{}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/><text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}%</text>", w - 20.0, y(v), y(v), left - 6.0, y(v) + 4.0, tick * 20);
    }
    let group = 120.0;
    let bar = (group - 30.0) / runs.len().max(1) as f64;
    for (i, name) in names.iter().enumerate() {
        let x0 = left + 10.0 + group * i as f64;
        for (j, s) in runs.iter().enumerate() {
            let (r, ci) = if name == "Overall" {
                (s.overall.rate, s.overall.bootstrap95)
            } else if let Some(c) = s.categories.get(name) {
                (c.rate, c.wilson95)
            } else {
                continue;
            };
            if r.is_nan() {
                continue;
            }
            let x = x0 + bar * j as f64;
            let _ = writeln!(out, "<rect x=\"{x:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\"/>", y(r), bar - 4.0, y(0.0) - y(r), COLORS[j % COLORS.len()]);
            let cx = x + (bar - 4.0) / 2.0;
            let _ = writeln!(out, "<line x1=\"{cx:.1}\" x2=\"{cx:.1}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"black\"/>", y(ci[0]), y(ci[1]));
            for v in ci {
                let _ = writeln!(out, "<line x1=\"{:.1}\" x2=\"{:.1}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"black\"/>", cx - 4.0, cx + 4.0, y(v), y(v));
            }
        }
        let _ = writeln!(out, "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>", x0 + (group - 30.0) / 2.0, h - bottom + 18.0, breakdown::label(name));
    }
    for (j, s) in runs.iter().enumerate() {
        let _ = writeln!(out, "<rect x=\"{:.1}\" y=\"10\" width=\"12\" height=\"12\" fill=\"{}\"/><text x=\"{:.1}\" y=\"21\">{}</text>", left + 160.0 * j as f64, COLORS[j % COLORS.len()], left + 16.0 + 160.0 * j as f64, s.policy);
    }
    let _ = writeln!(out, "<text x=\"{left}\" y=\"{:.1}\">Success by category; whiskers: Wilson 95% (Overall: bootstrap 95%)</text>", h - 12.0);
    out.push_str("</svg>\n");
    out
}

/// Rebuilds `summary.json`, `report.md` and `categories.svg` in a run directory.
pub fn write(dir: &Path) -> Result<Summary, RunDirError> {
    let run = RunDir::new(dir);
    let spec = run.spec()?;
    let mut summary = summarize(&spec, &run.records(&spec)?);
    summary.fingerprint = run.fingerprint()?;
    let files = [
        ("summary.json", serde_json::to_string_pretty(&summary).expect("summary serializes")),
        ("report.md", markdown(&summary)),
        ("categories.svg", svg_chart(std::slice::from_ref(&summary))),
    ];
    for (name, text) in files {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|e| RunDirError::Io { path, detail: e.to_string() })?;
    }
    Ok(summary)
}
