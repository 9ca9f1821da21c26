//! Offline scoring of world models (`wm-eval`): over a recorded dataset, a world model is sent a clip's first
//! frame, its state and the conditioning it asks for over its horizon (the recorded actions, or
//! the ground-truth gripper tracks), and its predicted frames are scored against the recorded
//! future frames with `scoring`'s protocol.
//!
//! Clips are drawn per task, the same for every world model given the same dataset, horizon,
//! count and seed, so two world models' scores pair clip by clip (`report`).

use std::collections::{BTreeMap, BTreeSet};

use libero_core::error::ErrorKind;
use libero_core::results::prediction::{self, Estimate, ViewMetrics};

use libero_core::results::stats;
use libero_dataset::read::{ReadError, Recorded, RecordedEpisode};
use libero_interface::{
    ActionChunk, Conditioning, FrameScores, Needs, Observation, PolicyError, Proprio, RgbImage, Rollout, TaskInfo,
    TrackSeries, WorldModel, mirrored_u,
};
use libero_policies::openpi::{self, RENDER_SIZE};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use libero_world_models::copy_last::CopyLastFrame;
use libero_world_models::metrics::frechet_distance;
use libero_world_models::remote::RemoteWorldModel;
use libero_world_models::scoring::{self, VIEWS};

pub mod networks;
pub mod oracle;

use networks::{Network, NetworkError};

#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("world model: {0}")]
    Model(#[from] PolicyError),
    #[error(transparent)]
    Network(#[from] NetworkError),
    #[error("{0}")]
    Protocol(String),
}

/// The learned metrics' networks `wm-eval` was given (`--metric-model`).
#[derive(Default)]
pub struct Networks {
    pub lpips: Option<Network>,
    pub fid: Option<Network>,
    pub fvd: Option<Network>,
}

impl Networks {
    /// Whether a metric needs every clip's features (FID, FVD), which scores do not keep: then a
    /// stopped world model is scored again from its first clip.
    pub fn need_every_clip(&self) -> bool {
        self.fid.is_some() || self.fvd.is_some()
    }
}

/// Per view, the features of the predicted and of the true frames (or clips).
type FeatureSets = BTreeMap<String, (Vec<Vec<f64>>, Vec<Vec<f64>>)>;

/// Which clips, and how long: the same for world models compared on them.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Protocol {
    /// Predicted steps per clip.
    pub horizon: usize,
    pub clips_per_task: usize,
    pub seed: u64,
}

/// A clip: episode `episode` of the dataset from its frame `start`, `horizon` steps on.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Clip {
    pub task: String,
    pub episode: usize,
    pub start: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClipScores {
    #[serde(flatten)]
    pub clip: Clip,
    pub views: BTreeMap<String, FrameScores>,
}

/// A clip the world model did not answer for: the error's kind (`episodes.jsonl`'s kinds:
/// `timeout`, `connection`, `server` for a remote that failed, `bad_reply` for a reply that
/// cannot be scored) and message. Its world model's later clips are not tried either.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NotScored {
    #[serde(flatten)]
    pub clip: Clip,
    pub error_kind: String,
    pub error: String,
}

impl NotScored {
    /// Where and why, in one line: "clip 12 of episode 3 (timeout: ...)".
    pub fn describe(&self) -> String {
        let first = self.error.lines().next().unwrap_or("");
        format!("clip {} of episode {} ({}: {first})", self.clip.start, self.clip.episode, self.error_kind)
    }
}

/// `scores.json`: one world model over one dataset's clips.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    pub world_model: String,
    pub dataset: String,
    pub protocol: Protocol,
    /// What a remote world model was given (the built-in ones ignore it).
    pub condition: Conditioning,
    /// The side frames are compared at.
    pub scoring_size: usize,
    pub metrics: ViewMetrics<Estimate>,
    pub per_step: ViewMetrics<Vec<f64>>,
    /// FID (over every predicted frame) and FVD (over the clips), per view, with their networks.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub distribution: ViewMetrics<f64>,
    pub clips: Vec<ClipScores>,
    /// Where the world model stopped (the metrics are over `clips` alone): `wm-eval --resume`
    /// scores the clips after the last one scored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped: Option<NotScored>,
}

impl Scores {
    /// Every metric's value per view, for the paper's table.
    pub fn means(&self) -> ViewMetrics<f64> {
        let mut m = prediction::means(&self.metrics);
        for (view, d) in &self.distribution {
            m.entry(view.clone()).or_default().extend(d.iter().map(|(k, v)| (k.clone(), *v)));
        }
        m
    }
}

/// FNV-1a: a task's clip stream depends on its id, not on where it sits in the dataset.
fn fnv(text: &str) -> u64 {
    text.bytes().fold(0xcbf29ce484222325, |h, b| (h ^ b as u64).wrapping_mul(0x100000001b3))
}

/// Per task, `clips_per_task` clips: clip c from the task's episodes in turn (dataset order,
/// those with at least horizon + 1 frames), its start uniform over the frames that leave a
/// whole horizon, drawn from a stream seeded by the task id and the protocol's seed.
pub fn clips(d: &Recorded, p: &Protocol) -> Vec<Clip> {
    let mut by_task: BTreeMap<&str, Vec<&RecordedEpisode>> = BTreeMap::new();
    for e in d.episodes.iter().filter(|e| e.len() > p.horizon) {
        by_task.entry(e.identity.task.as_str()).or_default().push(e);
    }
    let mut out = Vec::new();
    for (task, episodes) in by_task {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(fnv(task) ^ p.seed);
        for c in 0..p.clips_per_task {
            let e = episodes[c % episodes.len()];
            out.push(Clip { task: task.to_string(), episode: e.index, start: rng.gen_range(0..e.len() - p.horizon) });
        }
    }
    out
}

/// A world model as `wm-eval` runs it.
pub enum Model {
    CopyLastFrame,
    Remote(Box<RemoteWorldModel>),
    /// The simulator's own future: the recorded episodes re-run from their identities (see
    /// `oracle_frames`), frames at the recorded size and orientation by dataset-wide index.
    Oracle(BTreeMap<usize, [RgbImage; 2]>),
}

/// The recorded state as the episode's proprioception (openpi's 8-D: position, axis-angle,
/// the two gripper joints).
fn proprio(s: &[f32; 8]) -> Proprio {
    let aa = [s[3] as f64, s[4] as f64, s[5] as f64];
    let angle = (aa[0] * aa[0] + aa[1] * aa[1] + aa[2] * aa[2]).sqrt();
    let (sin, cos) = (angle / 2.0).sin_cos();
    let axis = |i: usize| if angle > 0.0 { aa[i] / angle } else { 0.0 };
    Proprio {
        eef_pos: [s[0] as f64, s[1] as f64, s[2] as f64],
        eef_quat: [cos, sin * axis(0), sin * axis(1), sin * axis(2)],
        gripper_qpos: vec![s[6] as f64, s[7] as f64],
        ..Proprio::default()
    }
}

/// The recorded gripper tracks over the clip's future, as a candidate's tracks are given:
/// upright pixels of a 256² image, per point then step (NaN where a point had no pixel).
fn future_tracks(e: &RecordedEpisode, clip: &Clip, horizon: usize, size: usize) -> TrackSeries {
    let scale = RENDER_SIZE as f64 / size as f64;
    VIEWS
        .iter()
        .enumerate()
        .map(|(v, view)| {
            let points = (0..e.tracks[v][0].len())
                .map(|k| {
                    (1..=horizon)
                        .map(|t| e.tracks[v][clip.start + t][k])
                        .map(|[u, y, _]| [mirrored_u(u as f64, size) * scale, y as f64 * scale])
                        .collect()
                })
                .collect();
            (view.to_string(), points)
        })
        .collect()
}

/// The model's rollout for clip `c` of episode `e` (`at`: the clip's first frame in the
/// dataset); a remote model is reset when the task changes.
#[allow(clippy::too_many_arguments)]
fn predict(
    model: &mut Model,
    task: &mut Option<String>,
    e: &RecordedEpisode,
    c: &Clip,
    horizon: usize,
    obs: &Observation,
    chunk: ActionChunk,
    conditioning: Conditioning,
    at: usize,
) -> Result<Rollout, PolicyError> {
    match model {
        Model::CopyLastFrame => {
            Ok(CopyLastFrame.predict(obs, &[chunk], conditioning, &Needs::default(), None)?.remove(0))
        }
        Model::Remote(remote) => {
            if task.as_ref() != Some(&e.identity.task) {
                let info = TaskInfo {
                    id: e.identity.task.clone(),
                    instruction: e.identity.instruction.clone(),
                    libero_language: e.identity.instruction.clone(),
                    ..TaskInfo::default()
                };
                remote.reset(&info, e.identity.seed)?;
                *task = Some(e.identity.task.clone());
            }
            remote.set_clip(c.episode, c.start);
            let mut r = remote.predict(obs, &[chunk], conditioning, &Needs::default(), None)?;
            if r.len() != 1 {
                return Err(PolicyError::BadReply(format!(
                    "the world model answered {} rollouts for one clip",
                    r.len()
                )));
            }
            Ok(r.remove(0))
        }
        Model::Oracle(resim) => Ok(Rollout {
            frames: VIEWS
                .iter()
                .enumerate()
                .map(|(v, view)| (view.to_string(), (1..=horizon).map(|t| resim[&(at + t)][v].mirrored()).collect()))
                .collect(),
            ..Rollout::default()
        }),
    }
}

/// Scores `model` on `clips` of `d`, keeping the scores of `kept` (an earlier, stopped run's
/// first clips, scored again only where FID or FVD need their features), calling
/// `progress(done, total)` after each clip. The model's failure on a clip stops it there and is
/// kept in [`Scores::stopped`] with what was scored before it; other errors (the dataset, a
/// network) are the run's.
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    d: &Recorded,
    clips: &[Clip],
    p: &Protocol,
    conditioning: Conditioning,
    name: &str,
    model: &mut Model,
    nets: &mut Networks,
    kept: &[ClipScores],
    mut progress: impl FnMut(usize, usize),
) -> Result<Scores, OfflineError> {
    let kept = if nets.need_every_clip() { &[][..] } else { kept };
    let kept = &kept[..kept.iter().zip(clips).take_while(|(k, c)| &k.clip == *c).count()];
    let episode = |i: usize| {
        d.episodes
            .iter()
            .find(|e| e.index == i)
            .ok_or_else(|| OfflineError::Protocol(format!("the dataset has no episode {i}")))
    };
    let mut wanted = BTreeSet::new();
    for c in &clips[kept.len()..] {
        let e = episode(c.episode)?;
        wanted.extend((c.start..=c.start + p.horizon).map(|t| e.from + t));
    }
    let frames = d.frames(&wanted)?;
    let upright = |v: usize, at: usize| frames[v][&at].mirrored();
    let mut out = kept.to_vec();
    let (mut fid, mut fvd) = (FeatureSets::new(), FeatureSets::new());
    let mut task = None;
    let mut stopped = None;
    for (n, c) in clips.iter().enumerate().skip(kept.len()) {
        let e = episode(c.episode)?;
        let at = e.from + c.start;
        let obs = Observation {
            step: c.start as u32,
            images: VIEWS.iter().enumerate().map(|(v, view)| (view.to_string(), upright(v, at))).collect(),
            state: proprio(&e.state[c.start]),
            instruction: e.identity.instruction.clone(),
            ..Observation::default()
        };
        let chunk = ActionChunk {
            actions: e.actions[c.start..c.start + p.horizon].iter().map(|a| a.map(|x| x as f64)).collect(),
            tracks: Some(future_tracks(e, c, p.horizon, d.size)),
            ..ActionChunk::default()
        };
        let truth: BTreeMap<String, Vec<RgbImage>> = VIEWS
            .iter()
            .enumerate()
            .map(|(v, view)| (view.to_string(), (1..=p.horizon).map(|t| upright(v, at + t)).collect()))
            .collect();
        let predicted = match predict(model, &mut task, e, c, p.horizon, &obs, chunk, conditioning, at) {
            Ok(r) => r,
            Err(err) => {
                let error_kind = ErrorKind::of_policy(&err).name().into();
                stopped = Some(NotScored { clip: c.clone(), error_kind, error: err.to_string() });
                break;
            }
        };
        let sized = |frames: &BTreeMap<String, Vec<RgbImage>>| -> BTreeMap<String, Vec<RgbImage>> {
            frames.iter().map(|(v, f)| (v.clone(), f.iter().map(scoring::at_scoring_size).collect())).collect()
        };
        let (predicted, truth) = (sized(&predicted.frames), sized(&truth));
        let mut views = scoring::score_views(&predicted, &truth)
            .map_err(|err| OfflineError::Protocol(format!("clip {} of episode {}: {err}", c.start, c.episode)))?;
        for (view, s) in views.iter_mut() {
            let steps = s.psnr.len();
            let (pv, tv) = (&predicted[view][..steps], &truth[view][..steps]);
            if let Some(net) = nets.lpips.as_mut() {
                s.lpips = pv.iter().zip(tv).map(|(a, b)| networks::lpips(net, a, b)).collect::<Result<_, _>>()?;
            }
            if let Some(net) = nets.fid.as_mut() {
                let sets = fid.entry(view.clone()).or_default();
                for (a, b) in pv.iter().zip(tv) {
                    sets.0.push(networks::image_features(net, a)?);
                    sets.1.push(networks::image_features(net, b)?);
                }
            }
            if let Some(net) = nets.fvd.as_mut() {
                let sets = fvd.entry(view.clone()).or_default();
                sets.0.push(networks::video_features(net, pv)?);
                sets.1.push(networks::video_features(net, tv)?);
            }
        }
        if views.is_empty() {
            return Err(OfflineError::Protocol(format!(
                "the world model predicted no agentview or wrist frames for clip {} of episode {}",
                c.start, c.episode
            )));
        }
        out.push(ClipScores { clip: c.clone(), views });
        progress(n + 1, clips.len());
    }
    let clusters: Vec<Vec<&BTreeMap<String, FrameScores>>> = out.iter().map(|c| vec![&c.views]).collect();
    let (metrics, per_step) = prediction::frame_metrics(&clusters);
    let mut distribution = ViewMetrics::new();
    for (metric, sets) in [("fid", fid), ("fvd", fvd)] {
        for (view, (a, b)) in sets {
            let v = frechet_distance(&a, &b).map_err(|e| {
                OfflineError::Protocol(format!("{} of {view}: {e} (score more clips)", metric.to_uppercase()))
            })?;
            distribution.entry(view).or_insert_with(BTreeMap::new).insert(metric.to_string(), v);
        }
    }
    Ok(Scores {
        world_model: name.to_string(),
        dataset: d.root.display().to_string(),
        protocol: p.clone(),
        condition: conditioning,
        scoring_size: openpi::MODEL_SIZE,
        metrics,
        per_step,
        distribution,
        clips: out,
        stopped,
    })
}

/// One clip's mean of a metric in a view.
fn clip_mean(c: &ClipScores, view: &str, metric: &str) -> Option<f64> {
    let v = c.views.get(view)?.values(metric);
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// `report.md`: the paper's table (a row per world model), each one's intervals and per-step
/// means, and for world models scored on the same clips, the paired differences against the
/// first.
pub fn report(all: &[Scores]) -> String {
    use std::fmt::Write as _;
    let mut out = String::from("# World model predictions\n\n");
    let first = &all[0];
    let _ = writeln!(
        out,
        "Dataset `{}`: {} clips ({} per task), horizon {}, clip seed {}; frames compared at {s}×{s}. Remote world models conditioned on: {}.\n",
        first.dataset,
        all.iter().map(|s| s.clips.len()).max().unwrap_or(0),
        first.protocol.clips_per_task,
        first.protocol.horizon,
        first.protocol.seed,
        all.iter()
            .filter(|s| !matches!(s.world_model.as_str(), "copy-last-frame" | "oracle"))
            .map(|s| format!("{} {}", s.world_model, s.condition.name()))
            .collect::<Vec<_>>()
            .join(", "),
        s = first.scoring_size
    );
    out.push_str(&prediction::paper_table(&all.iter().map(|s| (s.world_model.clone(), s.means())).collect::<Vec<_>>()));
    for s in all {
        if let Some(n) = &s.stopped {
            let _ = writeln!(
                out,
                "\n**{} is incomplete**: its row is over the {} clips scored before {} failed; `wm-eval --resume` goes on from there.",
                s.world_model,
                s.clips.len(),
                n.describe()
            );
        }
    }
    let _ = writeln!(
        out,
        "\nPSNR, SSIM and LPIPS: means over every predicted frame (PSNR of identical frames is written as 100 dB); FID over every predicted frame against every true one, FVD over the clips (docs: which networks).\n"
    );
    out.push_str(&prediction::interval_table(
        &all.iter().map(|s| (s.world_model.as_str(), &s.metrics, &s.per_step)).collect::<Vec<_>>(),
        "clips",
    ));
    let paired: Vec<&Scores> = all[1..]
        .iter()
        .filter(|s| {
            s.protocol == first.protocol && s.clips.iter().map(|c| &c.clip).eq(first.clips.iter().map(|c| &c.clip))
        })
        .collect();
    if !paired.is_empty() {
        let _ = writeln!(
            out,
            "\n## Paired against {}\n\nThe same clips scored for both; differences of clip means, 95% bootstrap intervals over clips.\n",
            first.world_model
        );
        let _ = writeln!(out, "| World model | View | Metric | Difference | 95% interval |");
        let _ = writeln!(out, "|---|---|---|---|---|");
        for s in paired {
            for view in VIEWS {
                for metric in prediction::METRICS {
                    let pairs: Vec<(f64, f64)> = s
                        .clips
                        .iter()
                        .zip(&first.clips)
                        .filter_map(|(a, b)| Some((clip_mean(a, view, metric)?, clip_mean(b, view, metric)?)))
                        .collect();
                    if pairs.is_empty() {
                        continue;
                    }
                    let (a, b): (Vec<f64>, Vec<f64>) = pairs.into_iter().unzip();
                    let diff = a.iter().zip(&b).map(|(x, y)| x - y).sum::<f64>() / a.len() as f64;
                    let [lo, hi] = stats::paired_mean_bootstrap(&a, &b, prediction::BOOTSTRAP_REPS, 0);
                    let v = |x: f64| prediction::value(metric, x);
                    let _ = writeln!(
                        out,
                        "| {} − {} | {view} | {metric} | {} | [{}, {}] |",
                        s.world_model,
                        first.world_model,
                        v(diff),
                        v(lo),
                        v(hi)
                    );
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_axis_angle_state_becomes_the_quaternion_it_came_from() {
        let q = [0.9f64.cos(), 0.0, 0.9f64.sin(), 0.0];
        let aa = libero_interface::quat_to_axis_angle(q);
        let p = proprio(&[0.1, 0.2, 0.3, aa[0] as f32, aa[1] as f32, aa[2] as f32, 0.04, -0.04]);
        let back = p.openpi_state();
        assert!((0..6).all(|i| (back[i] - [0.1, 0.2, 0.3, aa[0], aa[1], aa[2]][i]).abs() < 1e-6), "{back:?}");
        assert_eq!(fnv("a"), 0xaf63dc4c8601ec8c);
    }
}
