//! How well a world model predicted, over a run's decisions (`select:...,score=`) or over
//! `wm-eval`'s clips: PSNR and SSIM per view (over every scored frame, and after each horizon
//! step), and with `score=all` the selection accuracy and the regret. Intervals are 95%
//! bootstraps over episodes (or clips): the frames of one are not independent.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use libero_interface::{Decision, FrameScores};
use serde::{Deserialize, Serialize};

use crate::results::records::EpisodeResult;
use crate::results::stats;

pub const BOOTSTRAP_REPS: usize = 2_000;

/// The per-frame metrics, in the order tables list them (the TrAct paper's).
pub const METRICS: [&str; 3] = ["psnr", "ssim", "lpips"];
/// The metrics of a whole set of frames or clips, after them.
pub const DISTRIBUTION_METRICS: [&str; 2] = ["fid", "fvd"];

/// A mean, its 95% interval and how many clusters (episodes, clips) it is over.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub mean: f64,
    pub ci95: [f64; 2],
    pub n: usize,
}

impl Estimate {
    /// The pooled mean of the clusters' values, with a cluster bootstrap; none without values.
    pub fn of(clusters: &[Vec<f64>]) -> Option<Estimate> {
        let (sum, count) = clusters.iter().flatten().fold((0.0, 0), |(s, n), v| (s + v, n + 1));
        (count > 0).then(|| Estimate {
            mean: sum / count as f64,
            ci95: stats::cluster_bootstrap(clusters, BOOTSTRAP_REPS, 0),
            n: clusters.iter().filter(|c| !c.is_empty()).count(),
        })
    }
}

/// Per view, per metric.
pub type ViewMetrics<T> = BTreeMap<String, BTreeMap<String, T>>;

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PredictionSummary {
    pub decisions: usize,
    /// Candidates whose predictions were scored (one per decision with `score=executed`).
    pub scored_candidates: usize,
    pub metrics: ViewMetrics<Estimate>,
    /// The mean after each predicted step, the first step first.
    pub per_step: ViewMetrics<Vec<f64>>,
    /// How often the critic's choice over the predicted futures was its choice over the true
    /// ones (`score=all`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selection_accuracy: Option<Estimate>,
    /// The best candidate's true progress less the chosen one's (`score=all`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub regret: Option<Estimate>,
}

/// Metrics and per-step means of scored frames grouped in clusters (one cluster's
/// `FrameScores` per view, possibly several per cluster).
pub fn frame_metrics(
    clusters: &[Vec<&BTreeMap<String, FrameScores>>],
) -> (ViewMetrics<Estimate>, ViewMetrics<Vec<f64>>) {
    let (mut metrics, mut per_step) = (ViewMetrics::new(), ViewMetrics::new());
    let views: std::collections::BTreeSet<&String> = clusters.iter().flatten().flat_map(|v| v.keys()).collect();
    for view in views {
        for metric in METRICS {
            let grouped: Vec<Vec<f64>> = clusters
                .iter()
                .map(|c| c.iter().filter_map(|v| v.get(view)).flat_map(|s| s.values(metric).iter().copied()).collect())
                .collect();
            let Some(e) = Estimate::of(&grouped) else { continue };
            metrics.entry(view.clone()).or_default().insert(metric.to_string(), e);
            let mut steps: Vec<(f64, usize)> = Vec::new();
            for s in clusters.iter().flatten().filter_map(|v| v.get(view)) {
                for (t, v) in s.values(metric).iter().enumerate() {
                    if steps.len() <= t {
                        steps.push((0.0, 0));
                    }
                    steps[t] = (steps[t].0 + v, steps[t].1 + 1);
                }
            }
            per_step
                .entry(view.clone())
                .or_default()
                .insert(metric.to_string(), steps.iter().map(|(s, n)| s / *n as f64).collect());
        }
    }
    (metrics, per_step)
}

/// The run's prediction scores; none when no decision was scored.
pub fn summarize(episodes: &[EpisodeResult]) -> Option<PredictionSummary> {
    let run: Vec<&EpisodeResult> = episodes.iter().filter(|r| r.finished()).collect();
    let decisions: Vec<&Decision> =
        run.iter().flat_map(|r| &r.decisions).filter(|d| !d.predictions.is_empty()).collect();
    if decisions.is_empty() {
        return None;
    }
    let clusters: Vec<Vec<&BTreeMap<String, FrameScores>>> =
        run.iter().map(|r| r.decisions.iter().flat_map(|d| d.predictions.iter().map(|p| &p.views)).collect()).collect();
    let (metrics, per_step) = frame_metrics(&clusters);
    let per_episode = |f: &dyn Fn(&Decision) -> Option<f64>| -> Vec<Vec<f64>> {
        run.iter().map(|r| r.decisions.iter().filter_map(f).collect()).collect()
    };
    Some(PredictionSummary {
        decisions: decisions.len(),
        scored_candidates: decisions.iter().map(|d| d.predictions.len()).sum(),
        metrics,
        per_step,
        selection_accuracy: Estimate::of(&per_episode(&|d| {
            d.chose_as_over_truth().map(|same| if same { 1.0 } else { 0.0 })
        })),
        regret: Estimate::of(&per_episode(&|d| d.regret().filter(|r| r.is_finite()))),
    })
}

fn label(view: &str) -> &str {
    match view {
        "agentview" => "Agent",
        "wrist" => "Wrist",
        other => other,
    }
}

fn metric_label(metric: &str) -> String {
    let arrow = if metric == "psnr" || metric == "ssim" { "↑" } else { "↓" };
    format!("{} {arrow}", metric.to_uppercase())
}

/// Each view's and metric's mean.
pub fn means(m: &ViewMetrics<Estimate>) -> ViewMetrics<f64> {
    m.iter().map(|(v, ms)| (v.clone(), ms.iter().map(|(k, e)| (k.clone(), e.mean)).collect())).collect()
}

/// The TrAct paper's layout: a row per world model, a column per metric (PSNR, SSIM, LPIPS,
/// FID, FVD, those any row has) and view.
pub fn paper_table(rows: &[(String, ViewMetrics<f64>)]) -> String {
    let has = |view: &str, metric: &str| rows.iter().any(|(_, m)| m.get(view).is_some_and(|x| x.contains_key(metric)));
    let views: Vec<&str> =
        ["agentview", "wrist"].into_iter().filter(|v| rows.iter().any(|(_, m)| m.contains_key(*v))).collect();
    let columns: Vec<(&str, &str)> = METRICS
        .iter()
        .chain(&DISTRIBUTION_METRICS)
        .flat_map(|m| views.iter().map(move |v| (*m, *v)))
        .filter(|(m, v)| has(v, m))
        .collect();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| World model | {} |",
        columns.iter().map(|(m, v)| format!("{} {}", metric_label(m), label(v))).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(out, "|---|{}", "---|".repeat(columns.len()));
    for (name, m) in rows {
        let cells: Vec<String> = columns
            .iter()
            .map(|(metric, v)| m.get(*v).and_then(|x| x.get(*metric)).map_or("–".to_string(), |x| value(metric, *x)))
            .collect();
        let _ = writeln!(out, "| {name} | {} |", cells.join(" | "));
    }
    out
}

/// Each world model's means with their 95% intervals (bootstrapped over `over`) and the mean
/// after each predicted step, a line per view and metric.
/// One row of [`interval_table`]: a name, its estimates and its per-step means.
pub type IntervalRow<'a> = (&'a str, &'a ViewMetrics<Estimate>, &'a ViewMetrics<Vec<f64>>);

pub fn interval_table(rows: &[IntervalRow], over: &str) -> String {
    let mut out = format!(
        "| World model | View | Metric | Mean | 95% interval ({over}) | After each step |\n|---|---|---|---|---|---|\n"
    );
    for (name, metrics, per_step) in rows {
        for (view, m) in metrics.iter() {
            for (metric, e) in m {
                let steps = per_step
                    .get(view)
                    .and_then(|x| x.get(metric))
                    .map(|s| s.iter().map(|v| value(metric, *v)).collect::<Vec<_>>().join(" / "))
                    .unwrap_or_default();
                let _ = writeln!(
                    out,
                    "| {name} | {view} | {metric} | {} | [{}, {}] | {steps} |",
                    value(metric, e.mean),
                    value(metric, e.ci95[0]),
                    value(metric, e.ci95[1])
                );
            }
        }
    }
    out
}

/// As the paper writes them: PSNR in dB with two decimals, SSIM and LPIPS with three, FID and
/// FVD whole.
pub fn value(metric: &str, v: f64) -> String {
    match metric {
        "psnr" => format!("{v:.2}"),
        "fid" | "fvd" => format!("{v:.0}"),
        _ => format!("{v:.3}"),
    }
}

/// The report's section: the paper-layout table, the intervals, per-step means, selection.
pub fn markdown(name: &str, p: &PredictionSummary) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "## World model predictions\n");
    let _ = writeln!(
        out,
        "{} decisions scored, {} candidates' predictions against the simulator's true futures.\n",
        p.decisions, p.scored_candidates
    );
    out.push_str(&paper_table(&[(name.to_string(), means(&p.metrics))]));
    let _ = writeln!(out);
    out.push_str(&interval_table(&[(name, &p.metrics, &p.per_step)], "episodes"));
    let _ = writeln!(
        out,
        "\nPSNR of identical frames is written as 100 dB. Frames are compared at 224² (see the docs' \"Scoring world models\").\n"
    );
    if let Some(a) = p.selection_accuracy {
        let _ = writeln!(
            out,
            "Selection accuracy (the critic's choice over predicted futures equals its choice over the true ones): {:.1}% [{:.1}, {:.1}] over {} episodes.\n",
            100.0 * a.mean,
            100.0 * a.ci95[0],
            100.0 * a.ci95[1],
            a.n
        );
    }
    if let Some(r) = p.regret {
        let _ = writeln!(
            out,
            "Regret (best candidate's true progress less the chosen one's, in goal atoms): {:.3} [{:.3}, {:.3}].\n",
            r.mean, r.ci95[0], r.ci95[1]
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use libero_interface::{PredictionScores, TrueFutures};

    fn decision(psnr: f64, chosen: usize, truth: Option<(Vec<f64>, Vec<f64>)>) -> Decision {
        let views = BTreeMap::from([(
            "agentview".to_string(),
            FrameScores { psnr: vec![psnr, psnr - 2.0], ssim: vec![0.9, 0.8], ..FrameScores::default() },
        )]);
        Decision {
            step: 0,
            scores: vec![1.0, 0.0],
            chosen,
            predictions: vec![PredictionScores { candidate: chosen, views }],
            truth: truth.map(|(scores, progress)| TrueFutures { scores, progress }),
        }
    }

    #[test]
    fn decisions_summarize_per_view_step_and_choice() {
        let mut a = EpisodeResult::failed(
            "t",
            0,
            0,
            0,
            crate::error::EpisodeError::new(crate::error::ErrorKind::InvalidAction, ""),
        );
        (a.error, a.error_kind) = (None, None);
        a.decisions = vec![
            decision(30.0, 0, Some((vec![1.0, 0.0], vec![0.5, 0.75]))),
            decision(20.0, 0, Some((vec![0.0, 1.0], vec![0.25, 0.25]))),
        ];
        let p = summarize(&[a]).unwrap();
        assert_eq!((p.decisions, p.scored_candidates), (2, 2));
        assert_eq!(p.metrics["agentview"]["psnr"].mean, 24.0);
        assert_eq!(p.per_step["agentview"]["psnr"], vec![25.0, 23.0]);
        assert_eq!(p.selection_accuracy.unwrap().mean, 0.5);
        assert_eq!(p.regret.unwrap().mean, 0.125);
        let table = paper_table(&[("oracle".into(), means(&p.metrics))]);
        assert!(
            table.contains("| World model | PSNR ↑ Agent | SSIM ↑ Agent |")
                && table.contains("| oracle | 24.00 | 0.850 |"),
            "{table}"
        );
        assert!(summarize(&[]).is_none());
    }
}
