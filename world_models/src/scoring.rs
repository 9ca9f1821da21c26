//! Scoring a world model's predicted frames against the true ones, the same way online (a
//! `select:` run's `score=`) and offline (`wm-eval`): per view, after each predicted step, PSNR
//! and SSIM at the size world models are sent (openpi's 224²).
//!
//! Frames of any other size are brought to it as openpi's client brings its images
//! (`resize_with_pad`, PIL's bilinear filter, in openpi's orientation), so a world model that
//! predicts at its own resolution and the simulator's 256² frames meet on the same pixels, and
//! a world model that repeats the frame it was sent scores exactly as `copy-last-frame` does.

use std::collections::BTreeMap;

use libero_interface::{FrameScores, RgbImage, View};
use libero_policies::openpi::{self, MODEL_SIZE};

use crate::metrics::{self, MetricError};

/// The views scored, in the order reports list them.
pub const VIEWS: [&str; 2] = [View::Agentview.name(), View::Wrist.name()];

/// What `select:`'s `score=` scores at each decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Score {
    /// The executed candidate only: its prediction against what the simulator does with it.
    Executed,
    /// Every candidate, and the critic over the true futures (selection accuracy, regret).
    All,
}

impl Score {
    pub fn parse(text: &str) -> Option<Score> {
        match text {
            "executed" => Some(Score::Executed),
            "all" => Some(Score::All),
            _ => None,
        }
    }
}

/// An upright frame at the scoring size.
pub fn at_scoring_size(img: &RgbImage) -> RgbImage {
    if (img.width, img.height) == (MODEL_SIZE, MODEL_SIZE) {
        return img.clone();
    }
    openpi::resize_with_pad(&img.mirrored(), MODEL_SIZE, MODEL_SIZE).mirrored()
}

/// PSNR and SSIM per view for the steps both sides have (a world model may predict fewer or
/// more steps than were executed); views only one side has are left out.
pub fn score_views(
    predicted: &BTreeMap<String, Vec<RgbImage>>,
    truth: &BTreeMap<String, Vec<RgbImage>>,
) -> Result<BTreeMap<String, FrameScores>, MetricError> {
    let mut out = BTreeMap::new();
    for view in VIEWS {
        let (Some(p), Some(t)) = (predicted.get(view), truth.get(view)) else { continue };
        let mut s = FrameScores::default();
        for (p, t) in p.iter().zip(t) {
            let (p, t) = (at_scoring_size(p), at_scoring_size(t));
            s.psnr.push(metrics::psnr(&p, &t)?);
            s.ssim.push(metrics::ssim(&p, &t)?);
        }
        if !s.psnr.is_empty() {
            out.insert(view.to_string(), s);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(size: usize, shade: u8) -> RgbImage {
        let data = (0..size * size * 3).map(|i| ((i / 3) % size) as u8 / 2 + shade).collect();
        RgbImage { width: size, height: size, data }
    }

    #[test]
    fn frames_meet_at_the_scoring_size_and_only_shared_steps_count() {
        let truth = BTreeMap::from([
            ("agentview".to_string(), vec![frame(256, 10), frame(256, 20)]),
            ("wrist".to_string(), vec![frame(256, 0)]),
        ]);
        // The same frames at 224² (as a world model sent 224² images would return them) are perfect.
        let same: BTreeMap<String, Vec<RgbImage>> =
            truth.iter().map(|(k, v)| (k.clone(), v.iter().map(at_scoring_size).collect())).collect();
        let s = score_views(&same, &truth).unwrap();
        assert_eq!(s["agentview"].psnr, vec![metrics::IDENTICAL_DB; 2]);
        assert!(s["agentview"].ssim.iter().all(|v| (v - 1.0).abs() < 1e-12));
        // One predicted step of agentview, no wrist: one score, no wrist entry.
        let short = BTreeMap::from([("agentview".to_string(), vec![frame(256, 30)])]);
        let s = score_views(&short, &truth).unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(s["agentview"].psnr.len(), 1);
        assert!(s["agentview"].psnr[0] < 30.0);
        assert_eq!(Score::parse("all"), Some(Score::All));
        assert_eq!(Score::parse("some"), None);
    }
}
