//! Feature statistics as LeRobot computes them (`compute_stats.get_feature_stats`): min, max,
//! mean, std, count and the 1/10/50/90/99 % quantiles, per episode and aggregated over the dataset
//! (`aggregate_stats`: counts summed, means weighted, variances pooled, quantiles weighted).
//! NaN values (track points with no pixel) are left out. Images: per channel, in [0, 1], over
//! sampled frames and pixels, shaped (3, 1, 1).

use serde_json::{Value, json};

pub const QUANTILES: [(f64, &str); 5] = [(0.01, "q01"), (0.10, "q10"), (0.50, "q50"), (0.90, "q90"), (0.99, "q99")];

/// One feature's statistics, per component.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    /// Values counted, per component (NaNs left out).
    pub count: Vec<u64>,
    pub quantiles: Vec<Vec<f64>>,
}

impl Stats {
    /// Over `rows` rows of `width` components each.
    pub fn of(values: &[f32], width: usize) -> Stats {
        let mut s = Stats {
            min: vec![],
            max: vec![],
            mean: vec![],
            std: vec![],
            count: vec![],
            quantiles: vec![vec![]; QUANTILES.len()],
        };
        for c in 0..width {
            let mut col: Vec<f64> =
                values.iter().skip(c).step_by(width).map(|&v| v as f64).filter(|v| v.is_finite()).collect();
            col.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
            let n = col.len();
            let mean = if n == 0 { f64::NAN } else { col.iter().sum::<f64>() / n as f64 };
            let var = if n == 0 { f64::NAN } else { col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64 };
            s.min.push(col.first().copied().unwrap_or(f64::NAN));
            s.max.push(col.last().copied().unwrap_or(f64::NAN));
            s.mean.push(mean);
            s.std.push(var.sqrt());
            s.count.push(n as u64);
            for (k, (q, _)) in QUANTILES.iter().enumerate() {
                s.quantiles[k].push(quantile(&col, *q));
            }
        }
        s
    }

    /// Pools two statistics of the same feature.
    pub fn merge(&self, o: &Stats) -> Stats {
        let mut s = self.clone();
        for c in 0..self.mean.len() {
            let (n1, n2) = (self.count[c] as f64, o.count[c] as f64);
            let n = n1 + n2;
            if n2 == 0.0 {
                continue;
            }
            if n1 == 0.0 {
                s.min[c] = o.min[c];
                s.max[c] = o.max[c];
                s.mean[c] = o.mean[c];
                s.std[c] = o.std[c];
                s.count[c] = o.count[c];
                for k in 0..QUANTILES.len() {
                    s.quantiles[k][c] = o.quantiles[k][c];
                }
                continue;
            }
            let mean = (n1 * self.mean[c] + n2 * o.mean[c]) / n;
            let var = (n1 * (self.std[c].powi(2) + (self.mean[c] - mean).powi(2))
                + n2 * (o.std[c].powi(2) + (o.mean[c] - mean).powi(2)))
                / n;
            s.min[c] = self.min[c].min(o.min[c]);
            s.max[c] = self.max[c].max(o.max[c]);
            s.mean[c] = mean;
            s.std[c] = var.sqrt();
            s.count[c] = self.count[c] + o.count[c];
            for k in 0..QUANTILES.len() {
                s.quantiles[k][c] = (n1 * self.quantiles[k][c] + n2 * o.quantiles[k][c]) / n;
            }
        }
        s
    }

    /// As `meta/stats.json` holds it; `image` gives each value the (3, 1, 1) shape of LeRobot's
    /// image statistics, and count the number of frames.
    pub fn to_json(&self, image: bool) -> Value {
        // A component with no finite value (a track point never seen) has no statistics: 0, so
        // that the file stays JSON and a normaliser reads numbers.
        let finite = |x: &f64| if x.is_finite() { *x } else { 0.0 };
        let shape = |v: &[f64]| -> Value {
            if image {
                json!(v.iter().map(|x| json!([[finite(x)]])).collect::<Vec<_>>())
            } else {
                json!(v.iter().map(finite).collect::<Vec<_>>())
            }
        };
        let mut m = serde_json::Map::new();
        m.insert("min".into(), shape(&self.min));
        m.insert("max".into(), shape(&self.max));
        m.insert("mean".into(), shape(&self.mean));
        m.insert("std".into(), shape(&self.std));
        m.insert("count".into(), json!([self.count.iter().copied().max().unwrap_or(0)]));
        for (k, (_, name)) in QUANTILES.iter().enumerate() {
            m.insert((*name).into(), shape(&self.quantiles[k]));
        }
        Value::Object(m)
    }
}

/// numpy's default (linear) quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// An episode's image statistics from sampled frames: every `FRAME_STEP`-th frame, every
/// `PIXEL_STEP`-th pixel each way, channels in [0, 1].
#[derive(Debug, Clone, Default)]
pub struct ImageSampler {
    values: Vec<f32>,
    pub frames: u64,
}

const FRAME_STEP: usize = 5;
const PIXEL_STEP: usize = 4;

impl ImageSampler {
    pub fn add(&mut self, frame: usize, img: &libero_interface::RgbImage) {
        self.frames += 1;
        if !frame.is_multiple_of(FRAME_STEP) {
            return;
        }
        for y in (0..img.height).step_by(PIXEL_STEP) {
            for x in (0..img.width).step_by(PIXEL_STEP) {
                let p = &img.data[(y * img.width + x) * 3..][..3];
                self.values.extend(p.iter().map(|&v| v as f32 / 255.0));
            }
        }
    }

    /// Per-channel statistics, `count` the episode's frames (as LeRobot counts images).
    pub fn stats(&self) -> Stats {
        let mut s = Stats::of(&self.values, 3);
        s.count = vec![self.frames; 3];
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_match_numpy_and_pooling_equals_computing_at_once() {
        let a = [1.0f32, 10.0, 2.0, f32::NAN, 3.0, 30.0, 4.0, 40.0];
        let s = Stats::of(&a, 2);
        assert_eq!((s.min.clone(), s.max.clone(), s.count.clone()), (vec![1.0, 10.0], vec![4.0, 40.0], vec![4, 3]));
        assert!((s.mean[0] - 2.5).abs() < 1e-12 && (s.std[0] - 1.25f64.sqrt()).abs() < 1e-12);
        // np.quantile([1, 2, 3, 4], 0.1) = 1.3
        assert!((s.quantiles[1][0] - 1.3).abs() < 1e-12);
        let (x, y) = (Stats::of(&a[..4], 2), Stats::of(&a[4..], 2));
        let m = x.merge(&y);
        for c in 0..2 {
            assert!(
                (m.mean[c] - s.mean[c]).abs() < 1e-12
                    && (m.std[c] - s.std[c]).abs() < 1e-12
                    && m.count[c] == s.count[c]
            );
        }
    }
}
