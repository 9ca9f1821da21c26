//! LIBERO's episode protocol: wait with the dummy action, then query the policy, execute `replan`
//! actions of each chunk, and stop at the first step where the goal holds or at the step cap.

use std::collections::{BTreeMap, VecDeque};

use libero_interface::{Decision, Needs, Observation, Policy, Simulator, TrackSeries};
use serde::{Deserialize, Serialize};

use crate::error::{EpisodeError, ErrorKind};
use crate::observe::camera::Renderer;
use crate::observe::tracks::Tracker;
use crate::run::perturb::{self, Runtime};
use crate::run::sandbox::{Sandbox, SandboxTools, render_cameras};
use crate::run::start::Started;
use crate::sim::predicates;
use crate::sim::{DUMMY_ACTION, Env, EnvError};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Protocol {
    /// Dummy actions before the policy starts (openpi and LeRobot wait 10).
    pub wait_steps: u32,
    /// Actions of each chunk executed before the policy is asked again (openpi: 5).
    pub replan: usize,
    /// Policy steps allowed after the wait (the task's cap).
    pub max_steps: u32,
}

/// Accumulates predicted-versus-true track errors over the visible true points.
#[derive(Debug, Default, Clone)]
pub struct TrackScore {
    error_sum: f64,
    points: usize,
    within: [usize; 5],
    /// TAP-Vid's thresholds (1, 2, 4, 8, 16 px) are for 256² images; scaled to the image size.
    scale: f64,
}

impl TrackScore {
    pub fn new(image_size: usize) -> Self {
        TrackScore { scale: image_size as f64 / 256.0, ..Default::default() }
    }

    /// Compares step `k` of a prediction (per view, N × H × [u, v]) with the true tracks.
    pub fn add(&mut self, predicted: &TrackSeries, k: usize, truth: &libero_interface::Tracks) {
        for (view, gt) in [("agentview", &truth.agentview), ("wrist", &truth.wrist)] {
            let Some(pred) = predicted.get(view) else { continue };
            for (p, g) in pred.iter().zip(gt.points()) {
                let Some(uv) = p.get(k) else { continue };
                if g[2] != 1.0 {
                    continue;
                }
                let e = ((uv[0] - g[0]).powi(2) + (uv[1] - g[1]).powi(2)).sqrt();
                self.error_sum += e;
                self.points += 1;
                for (i, t) in [1.0, 2.0, 4.0, 8.0, 16.0].iter().enumerate() {
                    if e < t * self.scale {
                        self.within[i] += 1;
                    }
                }
            }
        }
    }

    /// `(mean pixel error, δ_avg)`, if any point was scored.
    pub fn result(&self) -> Option<(f64, f64)> {
        (self.points > 0).then(|| {
            let n = self.points as f64;
            (self.error_sum / n, self.within.iter().map(|w| *w as f64 / n).sum::<f64>() / 5.0)
        })
    }
}

/// How an episode ended, before it is labelled with its identity.
pub struct Outcome {
    pub success: bool,
    pub steps: u32,
    pub error: Option<EpisodeError>,
    pub tracks: Option<(f64, f64)>,
    pub decisions: Vec<Decision>,
    /// The policy server's own inference time over the episode, where it reports it.
    pub server_seconds: Option<f64>,
    /// Perturbations that started and ended, with their steps.
    pub perturbations: Vec<perturb::Event>,
}

/// What watches an episode besides its policy: a video, an export, a dataset.
pub trait Watcher {
    /// At the observation substep of the last wait step and of every policy step: the state a
    /// policy's images and proprioception are taken from, before the next action.
    fn observation(&mut self, _env: &mut Env) {}
    /// After each policy step, with the action it applied (`step` counts from 1).
    fn step(&mut self, env: &mut Env, step: u32, action: &[f64; 7]);
}

impl<W: Watcher + ?Sized> Watcher for &mut W {
    fn observation(&mut self, env: &mut Env) {
        (**self).observation(env)
    }
    fn step(&mut self, env: &mut Env, step: u32, action: &[f64; 7]) {
        (**self).step(env, step, action)
    }
}

/// A watcher of steps only, from a closure `|env, step, action|`.
pub struct OnStep<F>(F);

pub fn on_step<F: FnMut(&mut Env, u32, &[f64; 7])>(f: F) -> OnStep<F> {
    OnStep(f)
}

impl<F: FnMut(&mut Env, u32, &[f64; 7])> Watcher for OnStep<F> {
    fn step(&mut self, env: &mut Env, step: u32, action: &[f64; 7]) {
        (self.0)(env, step, action)
    }
}

/// Runs the protocol on an environment that has been reset, with `watcher` seeing every
/// observation and step.
pub fn run(
    env: &mut Env,
    mut renderer: Option<&mut Renderer>,
    policy: &mut dyn Policy,
    needs: &Needs,
    started: &Started,
    protocol: &Protocol,
    mut watcher: impl Watcher,
) -> Outcome {
    let task = &started.info;
    let mut decisions = Vec::new();
    let mut server_seconds: Option<f64> = None;
    let mut perturbations = started.perturbations.clone();
    // A perturbation that cannot be staged (no clear place to move an object to) is the
    // scene's failure, not the policy's.
    let staging = |e: &EnvError| EpisodeError::new(ErrorKind::Scene, e);
    // An episode that fails after a perturbation started still records it.
    let fail = |steps, e: EpisodeError, decisions: Vec<Decision>, rt: &mut Runtime| Outcome {
        success: false,
        steps,
        error: Some(e),
        tracks: None,
        decisions,
        server_seconds: None,
        perturbations: rt.take_events(),
    };
    let internal = |e: &dyn std::fmt::Display| EpisodeError::new(ErrorKind::Internal, e);
    if let Some(r) = renderer.as_deref_mut() {
        r.set_agentview_noise(started.agentview_noise);
    }
    let mut tracker = match needs.tracks.then(|| Tracker::new(env, needs.image_size.max(1))).transpose() {
        Ok(t) => t,
        Err(e) => return fail(0, internal(&e), decisions, &mut perturbations),
    };
    let mut sandbox = match needs
        .simulator
        .then(|| Tracker::new(env, if needs.image_size > 0 { needs.image_size } else { 256 }))
        .transpose()
    {
        Ok(t) => t.map(|tracker| SandboxTools { renderer: None, tracker, agentview_noise: started.agentview_noise }),
        Err(e) => return fail(0, internal(&e), decisions, &mut perturbations),
    };
    // Freezes and delays read the observations of steps the policy does not decide at, until
    // their windows end: those steps' observations, transformed as they are taken.
    let mut pending: Option<Observation> = None;
    let mut score = TrackScore::new(needs.image_size.max(1));
    let mut predicted: Option<(TrackSeries, usize)> = None;
    // The first observation is the last dummy step's, its images drawn at that step's
    // observation substep as every later one is (LIBERO's loop takes `obs` from `env.step`).
    let mut images = BTreeMap::new();
    let mut render_err = None;
    for w in 0..protocol.wait_steps {
        let last = w + 1 == protocol.wait_steps;
        let stepped = env.step(&DUMMY_ACTION, |e| {
            if last {
                render_cameras(renderer.as_deref_mut(), e, &needs.cameras, &mut images, &mut render_err);
                watcher.observation(e);
            }
        });
        if let Err(e) = stepped {
            return fail(0, internal(&e), decisions, &mut perturbations);
        }
    }
    if protocol.wait_steps == 0 {
        render_cameras(renderer.as_deref_mut(), env, &needs.cameras, &mut images, &mut render_err);
        watcher.observation(env);
    }
    if let Some(e) = render_err {
        return fail(0, internal(&e), decisions, &mut perturbations);
    }
    let mut plan: VecDeque<[f64; 7]> = VecDeque::new();
    let mut step = 0u32;
    // The first step where the goal holds ends the episode.
    let mut success = false;
    while step < protocol.max_steps {
        if let Err(e) = perturbations.before_step(step, env) {
            return fail(step, staging(&e), decisions, &mut perturbations);
        }
        if plan.is_empty() {
            let tracks = match tracker.as_mut().map(|t| t.anchor_grid(env).and_then(|_| t.observe(env))).transpose() {
                Ok(t) => t,
                Err(e) => return fail(step, internal(&e), decisions, &mut perturbations),
            };
            let mut obs = Observation {
                step,
                images: std::mem::take(&mut images),
                state: env.proprio().clone(),
                instruction: task.instruction.clone(),
                tracks,
                world: needs.privileged.then(|| crate::observe::world::snapshot(env)),
            };
            match pending.take() {
                Some(seen) => (obs.images, obs.state, obs.instruction) = (seen.images, seen.state, seen.instruction),
                None => perturbations.observe(&mut obs, step.checked_sub(1)),
            }
            let answer = match sandbox.as_mut() {
                Some(tools) => {
                    if let Err(e) = tools.tracker.anchor_grid(env) {
                        return fail(step, internal(&e), decisions, &mut perturbations);
                    }
                    let start = env.checkpoint();
                    let mut sim = Sandbox { env: &mut *env, start, tools };
                    let answer = policy.act_with(&obs, &mut sim);
                    let _ = sim.rewind();
                    answer
                }
                None => policy.act(&obs),
            };
            let chunk = match answer {
                Ok(c) => c,
                Err(e) => return fail(step, EpisodeError::policy("policy failed", &e), decisions, &mut perturbations),
            };
            if let Some(d) = chunk.decision {
                decisions.push(Decision { step, ..d });
            }
            if let Some(s) = chunk.server_seconds {
                *server_seconds.get_or_insert(0.0) += s;
            }
            if chunk.actions.is_empty() {
                break;
            }
            predicted = chunk.tracks.map(|p| (p, 0));
            plan.extend(chunk.actions.into_iter().take(protocol.replan.max(1)));
        }
        let action = perturbations.act(plan.pop_front().expect("plan is not empty"));
        // The policy sees the cameras only when it next decides, after the last action it asked
        // for: frames of the steps in between would never be looked at, and a frame costs far
        // more than the physics of a step.
        let every_frame = perturbations.every_frame();
        let observed = plan.is_empty() || every_frame;
        let mut render_err = None;
        let stepped = env.step(&action, |e| {
            if observed {
                render_cameras(renderer.as_deref_mut(), e, &needs.cameras, &mut images, &mut render_err);
            }
            watcher.observation(e);
        });
        if let Err(e) = stepped {
            let kind = match e {
                EnvError::ActionDim(_) | EnvError::ActionNotFinite(_) => ErrorKind::InvalidAction,
                EnvError::Unstable(_) => ErrorKind::Unstable,
                _ => ErrorKind::Internal,
            };
            return fail(step, EpisodeError::new(kind, e), decisions, &mut perturbations);
        }
        if let Some(e) = render_err {
            return fail(step, internal(&e), decisions, &mut perturbations);
        }
        if every_frame {
            let mut seen = Observation {
                step: step + 1,
                images: std::mem::take(&mut images),
                state: env.proprio().clone(),
                instruction: task.instruction.clone(),
                tracks: None,
                world: None,
            };
            perturbations.observe(&mut seen, Some(step));
            pending = Some(seen);
        } else {
            pending = None;
        }
        step += 1;
        if let (Some(t), Some((pred, k))) = (tracker.as_ref(), predicted.as_mut()) {
            match t.observe(env) {
                Ok(truth) => score.add(pred, *k, &truth),
                Err(e) => return fail(step, internal(&e), decisions, &mut perturbations),
            }
            *k += 1;
        }
        watcher.step(env, step, &action);
        let cs = &env.compiled;
        if (predicates::State { cs, data: env.data() }).all(&cs.scene.problem.goal) {
            success = true;
            break;
        }
    }
    Outcome {
        success,
        steps: step,
        error: None,
        tracks: score.result(),
        decisions,
        server_seconds,
        perturbations: perturbations.take_events(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn track_score_is_the_mean_error_and_tap_vid_delta() {
        let truth = libero_interface::Tracks {
            agentview: libero_interface::ViewTracks { gripper: vec![[10.0, 10.0, 1.0], [0.0, 0.0, 0.0]], grid: None },
            wrist: libero_interface::ViewTracks { gripper: vec![[50.0, 50.0, 1.0]], grid: Some(vec![[5.0, 5.0, 1.0]]) },
        };
        let pred: TrackSeries = [
            ("agentview".to_string(), vec![vec![[13.0, 14.0]], vec![[100.0, 100.0]]]),
            ("wrist".to_string(), vec![vec![[50.0, 50.0]], vec![[5.0, 35.0]]]),
        ]
        .into();
        let mut s = TrackScore::new(256);
        s.add(&pred, 0, &truth);
        // Errors 5, 0 and 30 px on the three visible points (the hidden one is not scored).
        let (err, delta) = s.result().unwrap();
        assert!((err - 35.0 / 3.0).abs() < 1e-12);
        // Within 1, 2, 4 px: 1 of 3; within 8 and 16 px: 2 of 3.
        assert!((delta - (1.0 + 1.0 + 1.0 + 2.0 + 2.0) / 15.0).abs() < 1e-12);
        assert!(TrackScore::new(256).result().is_none());
    }
}
