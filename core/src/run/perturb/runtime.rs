//! One episode's perturbations and what they have done: when each started and ends, what the
//! scene was like at the first step (for the triggers that ask how far something moved), and
//! what the policy saw and sent before (for freezes, delays and stale chunks).

use std::collections::{BTreeMap, VecDeque};

use libero_interface::{Observation, Proprio, RgbImage};
use rand::SeedableRng;

use super::{Effect, Event, Perturbation, Role, Trigger};
use super::{images, place, regress};
use crate::scene::Scene;
use crate::sim::{Env, EnvError};
use crate::task::goal::Goal;

/// How many observations and commands the runtime keeps (its queues' `maxlen`).
const KEPT: usize = 4;
/// How far the goal's object must have moved for `Preplace` (its `transported`).
const PREPLACE_LIFT: f64 = 0.025;
const PREPLACE_SLIDE: f64 = 0.05;

/// The steps a started perturbation acts at: from `from` until `until` (exclusive).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Span {
    from: u32,
    until: Option<u32>,
}

impl Span {
    fn holds(&self, t: u32) -> bool {
        t >= self.from && self.until.is_none_or(|u| t < u)
    }
}

#[derive(Debug, Clone)]
struct Item {
    p: Perturbation,
    span: Option<Span>,
    ended: bool,
}

/// What the policy was given: kept for freezes and delays.
#[derive(Debug, Clone)]
struct Seen {
    images: BTreeMap<String, RgbImage>,
    state: Proprio,
}

fn push<T>(queue: &mut VecDeque<T>, v: T) {
    if queue.len() == KEPT {
        queue.pop_front();
    }
    queue.push_back(v);
}

/// One episode's perturbations and what they have done (made by `run::start`, which stages the
/// static ones; the episode loop goes on with a copy).
#[derive(Debug, Clone)]
pub struct Runtime {
    items: Vec<Item>,
    goal: Goal,
    rng: rand_chacha::ChaCha8Rng,
    events: Vec<Event>,
    step: u32,
    /// Where the goal's entities were at the first step (`_saved_poses`).
    start: BTreeMap<String, [f64; 3]>,
    last_action: Option<[f64; 7]>,
    /// The policy's last commands, for a delay; those before a stale chunk's window, and the
    /// chunk being replayed.
    sent: VecDeque<[f64; 7]>,
    before: VecDeque<[f64; 7]>,
    stale: (Vec<[f64; 7]>, usize),
    previous: Option<Seen>,
    seen: VecDeque<Seen>,
    /// The episode's instruction.
    told: String,
}

impl Runtime {
    /// `stream` is the episode's random stream (the same episode draws the same noise);
    /// `instruction` is what the policy is told; `scene`'s goal resolves the roles.
    pub fn new(perturbations: &[Perturbation], stream: u64, instruction: &str, scene: &Scene) -> Self {
        Runtime {
            items: perturbations.iter().map(|p| Item { p: p.clone(), span: None, ended: false }).collect(),
            goal: Goal::of(&scene.problem, scene.class.workspace),
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(stream ^ 0x7065_7274_7572_6232),
            events: Vec::new(),
            step: 0,
            start: BTreeMap::new(),
            last_action: None,
            sent: VecDeque::new(),
            before: VecDeque::new(),
            stale: (Vec::new(), 0),
            previous: None,
            seen: VecDeque::new(),
            told: instruction.to_string(),
        }
    }

    /// Whether the policy's observation depends, from now on, on those of the steps it does not
    /// decide at (a freeze keeps the one before its window, a delay one of earlier steps) —
    /// until such a perturbation's window has ended: then the loop gives the runtime every
    /// step's observation, as LIBERO-PRO 2.0's `step` transforms each.
    pub fn every_frame(&self) -> bool {
        self.items.iter().any(|i| {
            !i.ended
                && matches!(
                    i.p.effect,
                    Effect::FreezeFrames | Effect::FreezeState | Effect::Delay { observation: 1.., .. }
                )
        })
    }

    /// When the episode has been reset, before the settling steps: the static cases (called by
    /// `run::start`, the one episode start).
    pub fn at_reset(&mut self, env: &mut Env) -> Result<(), EnvError> {
        for k in 0..self.items.len() {
            if self.items[k].p.trigger == Trigger::Reset {
                self.begin(k, 0, env)?;
            }
        }
        Ok(())
    }

    /// Before policy step `step` (from 0): windows that have run out end, triggers that hold
    /// fire and change the scene (`before_simulation_step`).
    pub fn before_step(&mut self, step: u32, env: &mut Env) -> Result<(), EnvError> {
        self.step = step;
        if step == 0 {
            for name in self.goal.entities.iter().chain(self.goal.path.iter().filter_map(|p| p.2.as_ref())) {
                if let Some(p) = env.entity_position(name) {
                    self.start.insert(name.clone(), p);
                }
            }
        }
        for k in 0..self.items.len() {
            match self.items[k].span {
                Some(Span { until: Some(end), .. }) if step >= end && !self.items[k].ended => {
                    self.items[k].ended = true;
                    // A prop leaves again (D04's `dynamic_asset_restored`).
                    if let Effect::Place { prop, .. } = &self.items[k].p.effect {
                        env.set_entity_pose(prop, [0.0, 0.0, -5.0], place::yaw(0.0))?;
                    }
                    let case = self.items[k].p.case.clone();
                    self.events.push(Event { step, case, event: "end".into(), detail: String::new() });
                }
                None if self.fires(&self.items[k].p.trigger, step, env) => self.begin(k, step, env)?,
                _ => {}
            }
        }
        Ok(())
    }

    fn begin(&mut self, k: usize, step: u32, env: &mut Env) -> Result<(), EnvError> {
        let window = self.items[k].p.window;
        self.items[k].span = Some(Span { from: step, until: (window > 0).then_some(step + window) });
        let effect = self.items[k].p.effect.clone();
        let detail = self.stage(&effect, env, self.items[k].p.trigger == Trigger::Reset)?;
        self.events.push(Event { step, case: self.items[k].p.case.clone(), event: "start".into(), detail });
        Ok(())
    }

    /// Whether `trigger` holds before step `step` (`_dynamic_triggered`).
    fn fires(&self, trigger: &Trigger, step: u32, env: &Env) -> bool {
        let eef = env.grip_pose().0;
        let near = |name: &str, d: f64| {
            env.entity_position(name).is_some_and(|p| (0..3).map(|i| (p[i] - eef[i]).powi(2)).sum::<f64>().sqrt() <= d)
        };
        let moved = |name: &str, lift: f64, slide: f64| {
            let (Some(p), Some(s)) = (env.entity_position(name), self.start.get(name)) else { return false };
            p[2] >= s[2] + lift || (p[0] - s[0]).hypot(p[1] - s[1]) >= slide
        };
        let closing = self.last_action.is_some_and(|a| a[6] > 0.0);
        // The entity a trigger watches: the goal's object, or what `of` names.
        let watched = |of: &Option<Role>| match of {
            Some(role) => self.goal.resolve(role).into_iter().next(),
            None => self.goal.object().map(str::to_string),
        };
        match trigger {
            Trigger::Reset => false,
            Trigger::Step(at) => step >= *at,
            Trigger::Near { distance } => self.goal.entities.iter().any(|e| near(e, *distance)),
            Trigger::Approach { distance, of } => watched(of).is_some_and(|o| near(&o, *distance)),
            Trigger::GraspAttempt { distance, of } => closing && watched(of).is_some_and(|o| near(&o, *distance)),
            Trigger::Transport { lift, slide, distance, any, of } => {
                let candidates: Vec<String> =
                    if *any { self.goal.entities.clone() } else { watched(of).into_iter().collect() };
                closing && candidates.iter().any(|c| moved(c, *lift, *slide) && near(c, *distance))
            }
            Trigger::PartialGoal { from } => step >= *from && regress::partial(env, &self.goal).is_some(),
            Trigger::Preplace { distance } => self
                .goal
                .path
                .as_ref()
                .is_some_and(|(o, to, _)| moved(o, PREPLACE_LIFT, PREPLACE_SLIDE) && near(to, *distance)),
        }
    }

    /// What an effect changes in the simulator when it starts (`at_reset`: a static case's), and
    /// what it did, for the event.
    fn stage(&mut self, effect: &Effect, env: &mut Env, at_reset: bool) -> Result<String, EnvError> {
        let goal = &self.goal;
        let first = |role| goal.resolve(role).into_iter().next().unwrap_or_default();
        Ok(match effect {
            Effect::Move { object, offset, yaw, drop } => {
                let name = first(object);
                let d = env.move_clear(&name, *offset, &[])?;
                let (mut pos, quat) = env.entity_pose(&name)?;
                if *drop && let Some(s) = self.start.get(&name) {
                    pos[2] = s[2];
                }
                let (s, c) = (yaw / 2.0).sin_cos();
                // World-frame yaw first: `_quaternion_multiply(_yaw_quaternion(yaw), current)`.
                let [w, x, y, z] = quat;
                let turned = [c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w];
                let n = turned.iter().map(|v| v * v).sum::<f64>().sqrt();
                env.set_entity_pose(&name, pos, turned.map(|v| v / n))?;
                format!("moved {name} by [{:.4}, {:.4}], turned {yaw} rad", d[0], d[1])
            }
            Effect::Swap { a, b } => {
                let (a, b) = (first(a), first(b));
                let ((pa, qa), (pb, qb)) = (env.entity_pose(&a)?, env.entity_pose(&b)?);
                env.set_entity_pose(&a, [pb[0], pb[1], pa[2]], qa)?;
                env.set_entity_pose(&b, [pa[0], pa[1], pb[2]], qb)?;
                format!("swapped {a} and {b}")
            }
            Effect::Recolor { objects, rgb } => {
                let names = goal.resolve(objects);
                let n = env.recolor(&names, *rgb);
                format!("recoloured {n} geoms of {}", names.join(", "))
            }
            Effect::Palette { lights } => {
                let n = env.shift_palette();
                env.dim_lights(*lights);
                format!("shifted {n} geoms' colours, lights × {lights}")
            }
            Effect::Lights { factor } => {
                env.dim_lights(*factor);
                format!("lights × {factor}")
            }
            Effect::Camera { camera, offset, fovy } => {
                env.shift_camera(camera, *offset, *fovy)?;
                format!("{camera} moved by {offset:?}, field of view × {fovy}")
            }
            Effect::Place { prop, at } => {
                let (mut pos, quat, by) = place::pose(goal, at, env)?;
                // Its runtime ignores the case's targets: the goal's object and receiver here.
                let mut ignored = goal.entities.clone();
                ignored.extend(goal.path.iter().flat_map(|p| [Some(p.0.clone()), p.2.clone()]).flatten());
                ignored.push(by);
                if at_reset && !env.is_clear(prop, [pos[0], pos[1]], 0.055, &ignored) {
                    pos[1] += 0.11;
                }
                env.set_entity_pose(prop, pos, quat)?;
                format!("placed {prop} at [{:.4}, {:.4}, {:.4}]", pos[0], pos[1], pos[2])
            }
            Effect::Regress => {
                let atom = regress::partial(env, goal).ok_or_else(|| EnvError::NotRegressible("(none)".into()))?;
                regress::regress(env, &atom, goal)?
            }
            Effect::ArmOffset { offset } => {
                env.offset_arm(offset);
                format!("arm joints + {offset:?}")
            }
            Effect::Restate { instruction } => instruction.replace("{instruction}", &self.told),
            _ => String::new(),
        })
    }

    /// The policy's observation and instruction, as the active perturbations change them.
    /// `taken` is the step after which it was taken; `None` for the first, taken after the
    /// settling steps, which only perturbations started at reset or at a given step change (its
    /// runtime transforms it before any trigger is checked; an instruction restated at step `t`
    /// is read from step `t + 1`, as `language_instruction` reads it).
    pub fn observe(&mut self, obs: &mut Observation, taken: Option<u32>) {
        let Runtime { items, rng, previous, seen, told, .. } = self;
        for item in items.iter() {
            let active = item.span.is_some_and(|s| match taken {
                Some(t) => s.holds(t),
                None => s.from == 0 && matches!(item.p.trigger, Trigger::Reset | Trigger::Step(_)),
            });
            if let Effect::Delay { observation: k @ 1.., .. } = item.p.effect {
                push(seen, Seen { images: obs.images.clone(), state: obs.state.clone() });
                if active && seen.len() > k {
                    let old = &seen[seen.len() - 1 - k];
                    (obs.images, obs.state) = (old.images.clone(), old.state.clone());
                }
                continue;
            }
            if !active {
                continue;
            }
            match &item.p.effect {
                Effect::Blackout => obs.images.values_mut().for_each(|i| i.data.fill(0)),
                Effect::Exposure { gain } => obs.images.values_mut().for_each(|i| images::expose(i, *gain)),
                Effect::Degrade { gain, sigma } => {
                    obs.images.values_mut().for_each(|i| images::degrade(i, *gain, *sigma, rng))
                }
                Effect::Shift { divisor } => obs.images.values_mut().for_each(|i| *i = images::shifted(i, *divisor)),
                Effect::Calibration { offset } => {
                    for k in 0..3 {
                        obs.state.eef_pos[k] += offset[k];
                        if let Some(q) = obs.state.joint_pos.get_mut(k) {
                            *q += offset[k];
                        }
                    }
                }
                Effect::FreezeFrames => {
                    if let Some(p) = previous {
                        obs.images = p.images.clone();
                    }
                }
                Effect::Restate { instruction } => obs.instruction = instruction.replace("{instruction}", told),
                Effect::FreezeState => {
                    if let Some(p) = previous {
                        (obs.images, obs.state) = (p.images.clone(), p.state.clone());
                    }
                }
                _ => {}
            }
        }
        // Kept only where a freeze may read it: a copy of every image at every decision otherwise.
        if items.iter().any(|i| matches!(i.p.effect, Effect::FreezeFrames | Effect::FreezeState)) {
            *previous = Some(Seen { images: obs.images.clone(), state: obs.state.clone() });
        }
    }

    /// The command the controller gets for the policy's `action` at this step.
    pub fn act(&mut self, action: [f64; 7]) -> [f64; 7] {
        let t = self.step;
        push(&mut self.sent, action);
        let mut applied = action;
        for item in &self.items {
            let Some(span) = item.span.filter(|s| s.holds(t)) else {
                if matches!(item.p.effect, Effect::StaleChunk { .. }) && item.span.is_none() {
                    push(&mut self.before, action);
                }
                continue;
            };
            match &item.p.effect {
                Effect::Takeover { action } => applied = *action,
                Effect::Gripper { command } => applied[6] = *command,
                Effect::Delay { action: k @ 1.., .. } if self.sent.len() > *k => {
                    applied = self.sent[self.sent.len() - 1 - k];
                }
                Effect::StaleChunk { chunk } => {
                    let (replay, at) = &mut self.stale;
                    if replay.is_empty() {
                        replay.extend(self.before.iter().skip(self.before.len().saturating_sub(*chunk)));
                    }
                    if let Some(a) = replay.get((*at).min(replay.len().saturating_sub(1))) {
                        applied = *a;
                    }
                    *at += 1;
                }
                Effect::HoldArm => {
                    if let Some(last) = self.last_action {
                        applied[..6].copy_from_slice(&last[..6]);
                    }
                }
                Effect::RepeatCommand if span.from == t => applied = self.last_action.unwrap_or(applied),
                _ => {}
            }
        }
        self.last_action = Some(applied);
        applied
    }

    /// The episode's events so far, in order (taken: a second call gives the later ones).
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }
}

#[cfg(test)]
#[path = "runtime_tests.rs"]
mod tests;
