//! Statistics for success rates: Wilson intervals, seed-level t-intervals, stratified bootstrap
//! (episodes resampled within each task × seed cell) and rliable's run-level stratified
//! bootstrap for the suite mean, the interquartile mean, and paired comparisons.

use rand::Rng;
use rand::SeedableRng;

/// z for a two-sided 95% normal interval.
pub const Z95: f64 = 1.959963984540054;

/// Wilson score interval for k successes in n trials (95%). `n = 0` gives `[0, 1]`.
pub fn wilson(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (n, p, z2) = (n as f64, k as f64 / n as f64, Z95 * Z95);
    let denom = 1.0 + z2 / n;
    let center = (p + z2 / (2.0 * n)) / denom;
    let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denom;
    [(center - half).max(0.0), (center + half).min(1.0)]
}

/// Two-sided 95% Student t quantile for `df` degrees of freedom (scipy's
/// `t.ppf(0.975, df)`), exact to about 1e-12: the `t` at which the tail
/// `I_{df/(df+t²)}(df/2, 1/2) / 2` is 0.025, found by bisection.
pub fn t95(df: usize) -> f64 {
    if df == 0 {
        return f64::INFINITY;
    }
    let v = df as f64;
    let tail = |t: f64| 0.5 * beta_regularized(v / (v + t * t), v / 2.0, 0.5);
    let (mut lo, mut hi) = (0.0, 1e3);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if tail(mid) > 0.025 {
            lo = mid
        } else {
            hi = mid
        }
        if hi - lo < 1e-13 {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The regularized incomplete beta function `I_x(a, b)`, by its continued fraction (modified
/// Lentz), on the side where it converges fast (Numerical Recipes' `betai`).
fn beta_regularized(x: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front = (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_fraction(x, a, b) / a
    } else {
        1.0 - front * beta_fraction(1.0 - x, b, a) / b
    }
}

fn beta_fraction(x: f64, a: f64, b: f64) -> f64 {
    let tiny = 1e-300;
    let (mut c, mut d) = (1.0, 1.0 - (a + b) * x / (a + 1.0));
    d = 1.0 / if d.abs() < tiny { tiny } else { d };
    let mut h = d;
    for m in 1..1000 {
        let m = m as f64;
        for num in [
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0)),
        ] {
            d = 1.0 + num * d;
            d = 1.0 / if d.abs() < tiny { tiny } else { d };
            c = 1.0 + num / c;
            c = if c.abs() < tiny { tiny } else { c };
            h *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, 9 terms: about 1e-15 relative).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 - x) = π / sin(πx).
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let sum: f64 = C[1..].iter().enumerate().map(|(i, c)| c / (x + i as f64 + 1.0)).sum::<f64>() + C[0];
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
}

/// Mean, standard error and t-based 95% interval of per-seed values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeedSummary {
    pub mean: f64,
    pub se: f64,
    pub ci95: [f64; 2],
}

pub fn seed_summary(values: &[f64]) -> SeedSummary {
    // Seeds without any episode (NaN) are left out; a rate's interval stays within [0, 1].
    let values: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let n = values.len();
    // No seed at all has no mean (not -0.0, the empty sum).
    let mean = if n == 0 { f64::NAN } else { values.iter().sum::<f64>() / n as f64 };
    if n < 2 {
        return SeedSummary { mean, se: f64::NAN, ci95: [f64::NAN, f64::NAN] };
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let se = (var / n as f64).sqrt();
    let h = t95(n - 1) * se;
    SeedSummary { mean, se, ci95: [(mean - h).max(0.0), (mean + h).min(1.0)] }
}

/// 25% trimmed mean (scipy's `trim_mean(x, 0.25)`): drop `floor(n/4)` values at each end.
pub fn iqm(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    let kept = &v[cut..v.len() - cut];
    if kept.is_empty() { f64::NAN } else { kept.iter().sum::<f64>() / kept.len() as f64 }
}

/// Episode outcomes grouped for bootstrapping: `cells[task][seed]` holds that cell's successes.
pub type Cells = Vec<Vec<Vec<bool>>>;

fn cell_rate(c: &[bool]) -> f64 {
    c.iter().filter(|s| **s).count() as f64 / c.len().max(1) as f64
}

/// Suite mean: the mean over tasks of each task's success rate (all seeds pooled).
pub fn suite_mean(cells: &Cells) -> f64 {
    // Tasks without any episode are left out rather than counted as 0.
    let rates: Vec<f64> = cells.iter().map(|t| t.concat()).filter(|e| !e.is_empty()).map(|e| cell_rate(&e)).collect();
    rates.iter().sum::<f64>() / rates.len().max(1) as f64
}

/// IQM over all task × seed scores, as rliable computes it over runs × tasks.
pub fn suite_iqm(cells: &Cells) -> f64 {
    iqm(&cells.iter().flat_map(|t| t.iter().filter(|c| !c.is_empty()).map(|c| cell_rate(c))).collect::<Vec<_>>())
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

fn resample(cells: &Cells, rng: &mut impl Rng) -> Cells {
    cells
        .iter()
        .map(|t| t.iter().map(|c| (0..c.len()).map(|_| c[rng.gen_range(0..c.len())]).collect()).collect())
        .collect()
}

/// Stratified bootstrap: episodes are resampled with replacement within each task × seed cell.
/// Returns percentile 95% intervals of the suite mean and the IQM.
pub fn bootstrap(cells: &Cells, reps: usize, seed: u64) -> ([f64; 2], [f64; 2]) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut means, mut iqms) = (Vec::with_capacity(reps), Vec::with_capacity(reps));
    for _ in 0..reps {
        let s = resample(cells, &mut rng);
        means.push(suite_mean(&s));
        iqms.push(suite_iqm(&s));
    }
    means.sort_by(f64::total_cmp);
    iqms.sort_by(f64::total_cmp);
    ([percentile(&means, 0.025), percentile(&means, 0.975)], [percentile(&iqms, 0.025), percentile(&iqms, 0.975)])
}

/// Paired comparison of run A against run B on the same task × seed × episode grid.
/// rliable's stratified bootstrap of the suite mean: runs (seeds) resampled with replacement
/// within each task, a task's score the pooled rate of the chosen runs. A 95% percentile
/// interval; with few seeds it is narrow and coarse, which is why the report shows it beside the
/// episode bootstrap rather than instead of it.
pub fn bootstrap_runs(cells: &Cells, reps: usize, seed: u64) -> [f64; 2] {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut means = Vec::with_capacity(reps);
    for _ in 0..reps {
        let s: Cells = cells
            .iter()
            .map(|t| {
                let runs: Vec<&Vec<bool>> = t.iter().filter(|c| !c.is_empty()).collect();
                (0..runs.len()).map(|_| runs[rng.gen_range(0..runs.len())].clone()).collect()
            })
            .collect();
        means.push(suite_mean(&s));
    }
    means.sort_by(f64::total_cmp);
    [percentile(&means, 0.025), percentile(&means, 0.975)]
}

/// 95% percentile interval of the pooled mean of `clusters`' values, the clusters (an episode's
/// decisions, a clip's frames) resampled with replacement: values within one are not independent.
pub fn cluster_bootstrap(clusters: &[Vec<f64>], reps: usize, seed: u64) -> [f64; 2] {
    let clusters: Vec<&Vec<f64>> = clusters.iter().filter(|c| !c.is_empty()).collect();
    if clusters.is_empty() {
        return [f64::NAN, f64::NAN];
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut means = Vec::with_capacity(reps);
    for _ in 0..reps {
        let (mut sum, mut n) = (0.0, 0);
        for _ in 0..clusters.len() {
            let c = clusters[rng.gen_range(0..clusters.len())];
            sum += c.iter().sum::<f64>();
            n += c.len();
        }
        means.push(sum / n as f64);
    }
    means.sort_by(f64::total_cmp);
    [percentile(&means, 0.025), percentile(&means, 0.975)]
}

/// 95% percentile interval of mean(a) − mean(b) over paired units (the same clip scored for two
/// world models), the pairs resampled together.
pub fn paired_mean_bootstrap(a: &[f64], b: &[f64], reps: usize, seed: u64) -> [f64; 2] {
    assert_eq!(a.len(), b.len(), "paired values");
    if a.is_empty() {
        return [f64::NAN, f64::NAN];
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut diffs: Vec<f64> = (0..reps)
        .map(|_| (0..a.len()).map(|_| rng.gen_range(0..a.len())).map(|i| a[i] - b[i]).sum::<f64>() / a.len() as f64)
        .collect();
    diffs.sort_by(f64::total_cmp);
    [percentile(&diffs, 0.025), percentile(&diffs, 0.975)]
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paired {
    /// mean(A) − mean(B).
    pub difference: f64,
    pub ci95: [f64; 2],
    /// rliable's probability that A improves on B: per task, the Mann–Whitney U statistic of A's
    /// per-seed rates over B's divided by n_A·n_B (ties count ½), averaged over tasks.
    pub probability_of_improvement: f64,
}

/// `a` and `b` must have the same shape; episode i of a cell is the same init state in both.
pub fn paired(a: &Cells, b: &Cells, reps: usize, seed: u64) -> Paired {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut diffs = Vec::with_capacity(reps);
    for _ in 0..reps {
        let (mut ra, mut rb): (Cells, Cells) = (Vec::new(), Vec::new());
        for (ta, tb) in a.iter().zip(b) {
            let (mut sa, mut sb) = (Vec::new(), Vec::new());
            for (ca, cb) in ta.iter().zip(tb) {
                let idx: Vec<usize> = (0..ca.len()).map(|_| rng.gen_range(0..ca.len())).collect();
                sa.push(idx.iter().map(|&i| ca[i]).collect());
                sb.push(idx.iter().map(|&i| cb[i]).collect());
            }
            ra.push(sa);
            rb.push(sb);
        }
        diffs.push(suite_mean(&ra) - suite_mean(&rb));
    }
    diffs.sort_by(f64::total_cmp);
    // Per task, the Mann–Whitney probability that a run of `a` beats a run of `b`, over the
    // cells with episodes; tasks without any are left out.
    let per_task: Vec<f64> = a
        .iter()
        .zip(b)
        .filter_map(|(ta, tb)| {
            let xa: Vec<f64> = ta.iter().filter(|c| !c.is_empty()).map(|c| cell_rate(c)).collect();
            let xb: Vec<f64> = tb.iter().filter(|c| !c.is_empty()).map(|c| cell_rate(c)).collect();
            let u: f64 = xa
                .iter()
                .map(|x| {
                    xb.iter()
                        .map(|y| {
                            if x > y {
                                1.0
                            } else if x == y {
                                0.5
                            } else {
                                0.0
                            }
                        })
                        .sum::<f64>()
                })
                .sum();
            (!xa.is_empty() && !xb.is_empty()).then(|| u / (xa.len() * xb.len()) as f64)
        })
        .collect();
    let poi = per_task.iter().sum::<f64>() / per_task.len().max(1) as f64;
    Paired {
        difference: suite_mean(a) - suite_mean(b),
        ci95: [percentile(&diffs, 0.025), percentile(&diffs, 0.975)],
        probability_of_improvement: poi,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn t_quantiles_are_exact() {
        // scipy 1.13.1: round(t.ppf(0.975, df), 9)
        for (df, q) in [
            (1, 12.706204736),
            (2, 4.30265273),
            (3, 3.182446305),
            (5, 2.570581836),
            (10, 2.228138852),
            (29, 2.045229642),
            (30, 2.042272456),
            (31, 2.039513446),
            (40, 2.02107539),
            (120, 1.979930405),
            (1000, 1.962339081),
        ] {
            assert!(close(t95(df), q, 1e-9), "{df}: {}", t95(df));
        }
        assert_eq!(t95(0), f64::INFINITY);
    }

    #[test]
    fn missing_cells_are_left_out_not_counted_as_zero() {
        // Task 0 has both seeds; task 1 only seed 0 (all successes).
        let cells: Cells = vec![vec![vec![true, false], vec![true, true]], vec![vec![true, true], vec![]]];
        assert!(close(suite_mean(&cells), (0.75 + 1.0) / 2.0, 1e-12));
        assert!(close(suite_iqm(&cells), iqm(&[0.5, 1.0, 1.0]), 1e-12));
        let s = seed_summary(&[0.5, f64::NAN, 0.7]);
        assert!(close(s.mean, 0.6, 1e-12));
        assert!(seed_summary(&[0.98, 1.0, 0.9]).ci95[1] <= 1.0, "intervals are clipped to [0, 1]");
        let [lo, hi] = bootstrap_runs(&cells, 200, 0);
        assert!(lo <= hi && (0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi));
    }

    #[test]
    fn wilson_matches_reference_values() {
        // shared/research/protocols.md §4.2
        for (k, n, lo, hi) in [
            (49, 50, 0.8950, 0.9965),
            (50, 50, 0.9287, 1.0),
            (45, 50, 0.7864, 0.9565),
            (0, 50, 0.0, 0.0713),
            (9, 10, 0.5958, 0.9821),
            (462, 500, 0.8974, 0.9441),
        ] {
            let [l, h] = wilson(k, n);
            assert!(close(l, lo, 5e-5) && close(h, hi, 5e-5), "{k}/{n}: [{l:.4}, {h:.4}]");
        }
    }

    #[test]
    fn seed_interval_by_hand() {
        // Three seeds at 0.8, 0.9, 0.7: mean 0.8, sd 0.1, se 0.1/sqrt(3), t(2) = 4.302652730.
        let s = seed_summary(&[0.8, 0.9, 0.7]);
        assert!(close(s.mean, 0.8, 1e-12));
        assert!(close(s.se, 0.1 / 3f64.sqrt(), 1e-12));
        assert!(close(s.ci95[0], 0.8 - 4.302652730 * 0.1 / 3f64.sqrt(), 1e-9));
        // 0.8 + 4.303 × 0.058 = 1.048, clipped to the rate's range.
        assert_eq!(s.ci95[1], 1.0);
    }

    #[test]
    fn iqm_trims_a_quarter_each_side() {
        assert!(close(iqm(&[0.0, 1.0, 0.5, 0.5, 0.6, 0.4, 0.9, 0.1]), (0.4 + 0.5 + 0.5 + 0.6) / 4.0, 1e-12));
    }

    #[test]
    fn cluster_and_paired_bootstraps_cover_their_means() {
        let clusters = vec![vec![1.0, 1.0], vec![3.0], vec![], vec![2.0, 4.0, 0.0]];
        let [lo, hi] = cluster_bootstrap(&clusters, 2000, 3);
        // The pooled mean is 11 / 6.
        assert!(lo < 11.0 / 6.0 && 11.0 / 6.0 < hi && lo >= 0.0 && hi <= 4.0);
        assert_eq!(cluster_bootstrap(&[vec![2.0, 2.0]], 10, 0), [2.0, 2.0]);
        assert!(cluster_bootstrap(&[], 10, 0)[0].is_nan());
        let a = [1.0, 2.0, 3.0, 4.0];
        let b = [0.5, 1.5, 2.5, 3.5];
        assert_eq!(paired_mean_bootstrap(&a, &b, 100, 0), [0.5, 0.5], "a constant difference has no spread");
    }

    #[test]
    fn bootstrap_agrees_with_the_binomial_standard_error() {
        // One task, one seed, 50 episodes at 0.5: the bootstrap mean interval ≈ 0.5 ± 1.96·0.0707.
        let cells: Cells = vec![vec![(0..50).map(|i| i % 2 == 0).collect()]];
        let (mean, iqm) = bootstrap(&cells, 20000, 1);
        assert!(close(mean[0], 0.5 - Z95 * 0.0707, 0.02) && close(mean[1], 0.5 + Z95 * 0.0707, 0.02), "{mean:?}");
        assert_eq!(mean, iqm, "with one score the IQM is the mean");
        // A constant outcome has a degenerate interval that contains it.
        let all: Cells = vec![vec![vec![true; 10]], vec![vec![false; 10]]];
        assert_eq!(bootstrap(&all, 100, 1).0, [0.5, 0.5]);
    }

    #[test]
    fn paired_difference_and_probability_of_improvement() {
        let a: Cells = vec![vec![vec![true; 10], vec![true; 10]], vec![[true, false].repeat(5), vec![true; 10]]];
        let b: Cells = vec![vec![vec![false; 10], vec![false; 10]], vec![[true, false].repeat(5), vec![false; 10]]];
        let p = paired(&a, &b, 2000, 3);
        assert!(close(p.difference, (1.0 + 0.75) / 2.0 - 0.25 / 2.0, 1e-12), "{p:?}");
        assert!(p.ci95[0] <= p.difference && p.difference <= p.ci95[1]);
        // Task 0: A beats B in all 4 seed pairs; task 1: rates (0.5, 1.0) vs (0.5, 0.0) → U = 0.5+1+1+1 = 3.5 of 4.
        assert!(close(p.probability_of_improvement, (1.0 + 3.5 / 4.0) / 2.0, 1e-12));
        let same = paired(&a, &a, 100, 3);
        assert_eq!(same.difference, 0.0);
        assert!(close(same.probability_of_improvement, 0.5, 1e-12));
    }
}
