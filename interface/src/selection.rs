//! What a selection loop's stages share: the proposer's request, the simulator an oracle steps,
//! a world model's rollouts and conditioning, the `WorldModel` and `Critic` traits, and the
//! decisions (with, under `score=`, how the predictions compared with the true futures) that the
//! episode log records.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::{ActionChunk, Needs, Observation, PolicyError, RgbImage, TaskInfo, TrackSeries, World};

/// One decision of a selection loop, as the episode log records it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Decision {
    /// Control step the decision was taken at.
    pub step: u32,
    pub scores: Vec<f64>,
    pub chosen: usize,
    /// With `score=`: how the world model's predicted frames compared with the simulator's
    /// true ones, for the executed candidate (`score=executed`) or every one (`score=all`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub predictions: Vec<PredictionScores>,
    /// With `score=all`: what the candidates' true futures were worth.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<TrueFutures>,
}

/// PSNR (dB), SSIM and (with an LPIPS network) LPIPS of predicted frames against the true ones,
/// one per predicted step.
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct FrameScores {
    pub psnr: Vec<f64>,
    pub ssim: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lpips: Vec<f64>,
}

impl FrameScores {
    /// A per-frame metric's values by name (`psnr`, `ssim`, `lpips`).
    pub fn values(&self, metric: &str) -> &[f64] {
        match metric {
            "psnr" => &self.psnr,
            "ssim" => &self.ssim,
            "lpips" => &self.lpips,
            _ => &[],
        }
    }
}

/// One candidate's predicted frames scored, per view.
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct PredictionScores {
    pub candidate: usize,
    pub views: BTreeMap<String, FrameScores>,
}

/// Every candidate's true future, as the critic and as the goal see it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct TrueFutures {
    /// The critic's scores of the true futures: its choice over them against its choice over
    /// the predicted ones is the selection accuracy.
    pub scores: Vec<f64>,
    /// The privileged critic's progress of each true final state: the best against the
    /// chosen one's is the regret.
    pub progress: Vec<f64>,
}

impl Decision {
    /// The first of the highest scores: how a selection loop chooses.
    pub fn argmax(scores: &[f64]) -> usize {
        scores.iter().enumerate().fold(0, |best, (i, s)| if *s > scores[best] { i } else { best })
    }

    /// Whether the critic would have chosen the same candidate over the true futures.
    pub fn chose_as_over_truth(&self) -> Option<bool> {
        self.truth.as_ref().filter(|t| !t.scores.is_empty()).map(|t| Decision::argmax(&t.scores) == self.chosen)
    }

    /// The best candidate's true progress less the chosen one's.
    pub fn regret(&self) -> Option<f64> {
        let p = &self.truth.as_ref()?.progress;
        let best = p.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        p.get(self.chosen).map(|c| best - c)
    }
}

/// What a selection loop asks its proposer for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleRequest {
    pub k: usize,
    /// Scales the proposer's sampling noise (1 is its own).
    pub noise_scale: f64,
    /// Actions per candidate, for proposers that plan to a horizon (a remote policy returns its
    /// own chunk length).
    pub horizon: usize,
}

/// The episode's simulator as an oracle may use it: actions are tried from the episode's
/// current state, and [`Simulator::rewind`] returns to it. The episode rewinds after the policy
/// returns, so nothing tried leaks into the episode.
pub trait Simulator {
    /// One control step, observed as the episode observes (images and proprioception at
    /// LIBERO's sampling substep, tracks and world after the step). Tracks' wrist grid is the
    /// one anchored where the simulator started.
    fn step(&mut self, action: &[f64; 7], needs: &Needs) -> Result<Observation, PolicyError>;
    fn rewind(&mut self) -> Result<(), PolicyError>;
}

/// What a world model predicts for one candidate.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rollout {
    /// Per view, the predicted upright frames after each step.
    pub frames: BTreeMap<String, Vec<RgbImage>>,
    /// When the model predicts tracks.
    pub tracks: Option<TrackSeries>,
    /// The true final state, from an oracle world model only.
    pub world: Option<World>,
}

/// What a world model is conditioned on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Conditioning {
    /// The candidates' planned tracks (TWM, TrAct).
    Tracks,
    /// The candidates' actions (AWM, VLAT+AWM).
    Actions,
}

impl Conditioning {
    /// As `select:`'s `condition=` and `wm-eval --condition` spell it.
    pub fn name(self) -> &'static str {
        match self {
            Conditioning::Tracks => "tracks",
            Conditioning::Actions => "actions",
        }
    }

    pub fn parse(text: &str) -> Option<Conditioning> {
        [Conditioning::Tracks, Conditioning::Actions].into_iter().find(|c| c.name() == text)
    }
}

/// Predicts the outcome of candidate chunks from the current observation.
pub trait WorldModel: Send {
    /// Opens whatever the world model talks to (a server's websocket and its metadata frame) and
    /// fails if it cannot, so a run can refuse to start rather than fail every episode. Local
    /// world models are always ready.
    fn connect(&mut self) -> Result<(), PolicyError> {
        Ok(())
    }
    /// What it reads of the decision's observation (a remote one sends both cameras), which the
    /// selection loop asks the episode for when its proposer does not.
    fn observes(&self) -> Needs {
        Needs::default()
    }
    fn reset(&mut self, _task: &TaskInfo, _seed: u64) -> Result<(), PolicyError> {
        Ok(())
    }
    /// One rollout per candidate; `want` says what the critic will read (cameras, size, world).
    fn predict(
        &mut self,
        obs: &Observation,
        candidates: &[ActionChunk],
        conditioning: Conditioning,
        want: &Needs,
        sim: Option<&mut dyn Simulator>,
    ) -> Result<Vec<Rollout>, PolicyError>;
}

/// Scores predicted rollouts against the instruction (higher is better).
pub trait Critic: Send {
    /// What the critic reads from a rollout: cameras and image size, or the privileged world.
    fn needs(&self) -> Needs;
    /// What it reads of the decision's observation, as [`WorldModel::observes`].
    fn observes(&self) -> Needs {
        Needs::default()
    }
    /// Opens whatever the critic talks to (a server's websocket and its metadata frame) and
    /// fails if it cannot, so a run can refuse to start rather than fail every episode. Local
    /// critics are always ready.
    fn connect(&mut self) -> Result<(), PolicyError> {
        Ok(())
    }
    fn reset(&mut self, _task: &TaskInfo, _seed: u64) -> Result<(), PolicyError> {
        Ok(())
    }
    fn score(&mut self, obs: &Observation, rollouts: &[Rollout]) -> Result<Vec<f64>, PolicyError>;
}
