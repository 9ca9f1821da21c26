//! A run's summary written out: Markdown (`report.md`), CSV, LaTeX, the SVG chart, and
//! `summary.json`. Everything is rebuilt from the run directory, so `report DIR` can redo it
//! at any time.

use std::fmt::Write as _;
use std::path::Path;

use crate::results::run_dir::{RunDir, RunDirError};
use crate::results::summary::{self, Summary};
use crate::results::{breakdown, prediction};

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
    let _ = writeln!(
        out,
        "| Policy | {} | Overall |",
        names.iter().map(|n| breakdown::label(n)).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(out, "|---|{}---|", "---|".repeat(names.len()));
    let cells: Vec<String> = names
        .iter()
        .map(|n| &s.categories[n])
        .map(|c| if s.seeds.len() > 1 { format!("{} ± {}", pct(c.rate), pct(c.se)) } else { pct(c.rate) })
        .collect();
    let overall = if s.seeds.len() > 1 {
        format!("{} ± {}", pct(s.overall.rate), pct(s.overall.se))
    } else {
        pct(s.overall.rate)
    };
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
        let e = summary::mean_of(s.tasks.iter().filter_map(|t| t.track_error)).unwrap_or(f64::NAN);
        let d = summary::mean_of(s.tasks.iter().filter_map(|t| t.track_delta_avg)).unwrap_or(f64::NAN);
        let _ = writeln!(out, "Predicted tracks: mean error {e:.2} px, TAP-Vid δ_avg {}.\n", pct(d));
    }
    if !s.errors_by_kind.is_empty() {
        let kinds: Vec<String> = s.errors_by_kind.iter().map(|(k, n)| format!("{k} {n}")).collect();
        let _ = writeln!(out, "Episodes that ended in an error, by kind: {}.\n", kinds.join(", "));
    }
    if let (Some(all), Some(server)) = (s.seconds_per_episode, s.server_seconds_per_episode) {
        let _ = writeln!(
            out,
            "Time per episode: {all:.1} s, of which the policy server inferred {server:.1} s (its `server_timing`).\n"
        );
    }
    let not_run: usize = s.tasks.iter().map(|t| t.not_run).sum();
    if not_run > 0 {
        let what = if not_run == 1 { "1 episode was".to_string() } else { format!("{not_run} episodes were") };
        let _ = writeln!(
            out,
            "**{what} not run** (the infrastructure failed: see the kinds above); left out of every rate; `eval --resume` runs them.\n"
        );
    }
    out.push_str(&breakdown::tables(s, false));
    if let Some(p) = &s.world_model {
        // The row is the world model's, as `select:`'s `world_model=` names it.
        let name = s.policy.split(',').find_map(|f| f.strip_prefix("world_model=")).unwrap_or(&s.policy);
        out.push_str(&prediction::markdown(name, p));
    }
    let _ = writeln!(out, "## By task\n");
    let _ =
        writeln!(out, "| Task | Category | Embodiment | Successes | Rate | Wilson 95% | Per seed | Errors | Not run |");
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
    let mut out = String::from(
        "task,category,embodiment,successes,episodes,rate,wilson_lo,wilson_hi,errors,not_run,base_suite,dimension,level\n",
    );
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
    let best: Vec<f64> = names
        .iter()
        .map(|n| runs.iter().filter_map(|s| value(s, n).map(|v| v.0)).fold(f64::NEG_INFINITY, f64::max))
        .collect();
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
        let _ = writeln!(
            out,
            "Policy & {} & Overall \\\\\n\\midrule",
            names.iter().map(|n| latex_escape(breakdown::label(n))).collect::<Vec<_>>().join(" & ")
        );
    } else {
        let _ = writeln!(
            out,
            "| Policy | {} | Overall |",
            names.iter().map(|n| breakdown::label(n)).collect::<Vec<_>>().join(" | ")
        );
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
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n"
    );
    let _ = writeln!(out, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
    for tick in 0..=5 {
        let v = tick as f64 / 5.0;
        let _ = writeln!(
            out,
            "<line x1=\"{left}\" x2=\"{}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/><text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{}%</text>",
            w - 20.0,
            y(v),
            y(v),
            left - 6.0,
            y(v) + 4.0,
            tick * 20
        );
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
            let _ = writeln!(
                out,
                "<rect x=\"{x:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\"/>",
                y(r),
                bar - 4.0,
                y(0.0) - y(r),
                COLORS[j % COLORS.len()]
            );
            let cx = x + (bar - 4.0) / 2.0;
            let _ = writeln!(
                out,
                "<line x1=\"{cx:.1}\" x2=\"{cx:.1}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"black\"/>",
                y(ci[0]),
                y(ci[1])
            );
            for v in ci {
                let _ = writeln!(
                    out,
                    "<line x1=\"{:.1}\" x2=\"{:.1}\" y1=\"{:.1}\" y2=\"{:.1}\" stroke=\"black\"/>",
                    cx - 4.0,
                    cx + 4.0,
                    y(v),
                    y(v)
                );
            }
        }
        let _ = writeln!(
            out,
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
            x0 + (group - 30.0) / 2.0,
            h - bottom + 18.0,
            breakdown::label(name)
        );
    }
    for (j, s) in runs.iter().enumerate() {
        let _ = writeln!(
            out,
            "<rect x=\"{:.1}\" y=\"10\" width=\"12\" height=\"12\" fill=\"{}\"/><text x=\"{:.1}\" y=\"21\">{}</text>",
            left + 160.0 * j as f64,
            COLORS[j % COLORS.len()],
            left + 16.0 + 160.0 * j as f64,
            s.policy
        );
    }
    let _ = writeln!(
        out,
        "<text x=\"{left}\" y=\"{:.1}\">Success by category; whiskers: Wilson 95% (Overall: bootstrap 95%)</text>",
        h - 12.0
    );
    out.push_str("</svg>\n");
    out
}

/// Rebuilds `summary.json`, `report.md` and `categories.svg` in a run directory.
pub fn write(dir: &Path) -> Result<Summary, RunDirError> {
    let run = RunDir::new(dir);
    let spec = run.spec()?;
    let mut summary = summary::summarize(&spec, &run.records(&spec)?);
    summary.fingerprint = run.fingerprint()?;
    let files = [
        ("summary.json", serde_json::to_string_pretty(&summary).expect("summary serializes")),
        ("report.md", markdown(&summary)),
        ("categories.svg", svg_chart(std::slice::from_ref(&summary))),
    ];
    for (name, text) in files {
        let path = dir.join(name);
        super::run_dir::replace_file(&path, text.as_bytes())
            .map_err(|e| RunDirError::Io { path, detail: e.to_string() })?;
    }
    Ok(summary)
}
