//! Perturbations during an episode, as data (LIBERO-PRO 2.0's dynamic cases): a trigger, a
//! window, an effect and its restore. The episode loop asks the runtime at three places only —
//! before each policy step (triggers fire, windows end), on the policy's observation, and on the
//! action on its way to the controller — so a new perturbation is a new value, not a new branch
//! of the loop. Each start and end is an [`Event`] of the episode's record.
//!
//! The effects follow LIBERO-PRO 2.0's `NonPhysicalPerturbationRuntime`
//! (`transform_observation`, `transform_action`): built so far are the observation path (images
//! black, darkened, degraded, shifted or frozen; the state offset), the action path (the arm
//! held, a command repeated) and the language path (the instruction restated). Scene effects (teleports with a collision check,
//! occluders, obstacles, lights, the camera) are not built yet.

use std::collections::BTreeMap;

use libero_interface::{Observation, RgbImage};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// What starts a perturbation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Trigger {
    /// At this policy step (LIBERO-PRO 2.0's `task_phase` events start at step 48).
    Step(u32),
}

/// What a perturbation does while it is active.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Effect {
    /// Every image the policy gets is black (D08's `camera_dropout_then_restore`: its runtime's
    /// `np.zeros_like`); fresh images again at the end.
    Blackout,
    /// Every image's values scaled by `gain`, truncated to bytes as NumPy's `astype(uint8)`
    /// truncates (D09's `light_shadow_or_exposure_change`: its runtime's 0.45).
    Exposure { gain: f32 },
    /// Every image's values scaled by `gain` plus Gaussian noise of `sigma` grey levels (from the
    /// episode's stream), clipped to bytes (S19's
    /// `compression_noise_blur_exposure_contamination_or_depth_holes`: its runtime's 0.82 and 12).
    Degrade { gain: f64, sigma: f64 },
    /// Every image's content moved up and left by `1/divisor` of its size, wrapping round (S16's
    /// `intrinsics_fov_resolution_crop_or_distortion`: its runtime's `np.roll` by a twentieth of
    /// robosuite's bottom-up image, rows forward, columns back).
    Shift { divisor: usize },
    /// `offset` added to the end effector's position and to the first three joint positions the
    /// policy reads (S18's `base_tcp_joint_zero_or_grasp_center_calibration`: its runtime's
    /// `[0.006, -0.004, 0.003]`).
    Calibration { offset: [f64; 3] },
    /// The policy keeps seeing the images of the first observation of the window (D10's
    /// `drop_repeat_or_freeze_frames`, frozen); fresh frames again at the end.
    FreezeFrames,
    /// The arm's six commands stay the last ones applied before the window; the gripper's pass
    /// (D13's `delay_jitter_or_desynchronization`: its runtime's `current[:-1] = previous[:-1]`).
    HoldArm,
    /// At the window's first step the command applied before is applied again instead of the
    /// policy's (D14's `command_drop_or_repeat`).
    RepeatCommand,
    /// The controller gets `action` instead of the policy's for the window (D16's
    /// `bounded_action_takeover_or_reachable_state_offset`: its runtime's action, 0.12 on x and 0
    /// elsewhere, for 6 steps).
    Takeover { action: [f64; 7] },
    /// The instruction becomes `instruction` for the rest of the episode, `{instruction}` in it
    /// standing for the episode's own (D21's `equivalent_restatement_or_clarification`; no
    /// restore).
    Restate { instruction: String },
}

/// One perturbation of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Perturbation {
    /// The case it stands for (`D10`, ...), as events name it.
    pub case: String,
    pub trigger: Trigger,
    /// Policy steps it acts for once triggered (0: until the episode ends).
    pub window: u32,
    pub effect: Effect,
}

impl Perturbation {
    pub fn validate(&self) -> Result<(), String> {
        match &self.effect {
            Effect::Exposure { gain } if !(gain.is_finite() && *gain >= 0.0) => {
                Err(format!("exposure: gain {gain} must be a finite number, 0 or more"))
            }
            Effect::Degrade { gain, sigma }
                if !(gain.is_finite() && *gain >= 0.0 && sigma.is_finite() && *sigma >= 0.0) =>
            {
                Err(format!("degrade: gain {gain} and sigma {sigma} must be finite numbers, 0 or more"))
            }
            Effect::Shift { divisor: 0 } => Err("shift: the divisor must be at least 1".into()),
            Effect::Takeover { action } if !action.iter().all(|v| v.is_finite() && v.abs() <= 1.0) => {
                Err(format!("takeover: action {action:?} must be finite, within -1..=1"))
            }
            Effect::Calibration { offset } if !offset.iter().all(|v| v.is_finite()) => {
                Err(format!("calibration: offset {offset:?} must be finite"))
            }
            Effect::Restate { instruction } if instruction.trim().is_empty() => {
                Err("restate: an empty instruction".into())
            }
            _ => Ok(()),
        }
    }
}

/// A perturbation starting or ending, at a policy step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub step: u32,
    pub case: String,
    /// `start` or `end`.
    pub event: String,
    /// What it did (a restatement's text).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Waiting,
    /// Since `from`, until `until` (exclusive) if the window ends.
    Active {
        from: u32,
        until: Option<u32>,
    },
    Done,
}

/// One episode's perturbations and what they have done.
pub struct Runtime {
    items: Vec<(Perturbation, Phase)>,
    rng: rand_chacha::ChaCha8Rng,
    events: Vec<Event>,
    step: u32,
    frozen: Option<BTreeMap<String, RgbImage>>,
    last_action: Option<[f64; 7]>,
    /// The episode's instruction, and the one a restatement gave.
    told: String,
    instruction: Option<String>,
}

impl Runtime {
    /// `stream` is the episode's random stream (the same episode draws the same noise);
    /// `instruction` is what the policy is told.
    pub fn new(perturbations: &[Perturbation], stream: u64, instruction: &str) -> Self {
        Runtime {
            items: perturbations.iter().map(|p| (p.clone(), Phase::Waiting)).collect(),
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(stream ^ 0x7065_7274_7572_6232),
            events: Vec::new(),
            step: 0,
            frozen: None,
            last_action: None,
            told: instruction.to_string(),
            instruction: None,
        }
    }

    /// The active perturbations' effects, with the step each started.
    fn active(&self) -> impl Iterator<Item = (&Effect, u32)> {
        self.items.iter().filter_map(|(p, phase)| match phase {
            Phase::Active { from, .. } => Some((&p.effect, *from)),
            _ => None,
        })
    }

    /// Before policy step `step` (from 0): windows that have run out end, triggers due fire.
    pub fn before_step(&mut self, step: u32) {
        self.step = step;
        for (p, phase) in &mut self.items {
            match *phase {
                Phase::Active { until: Some(end), .. } if step >= end => {
                    *phase = Phase::Done;
                    self.events.push(Event { step, case: p.case.clone(), event: "end".into(), detail: String::new() });
                    if p.effect == Effect::FreezeFrames {
                        self.frozen = None;
                    }
                }
                Phase::Waiting if matches!(p.trigger, Trigger::Step(at) if step >= at) => {
                    *phase = Phase::Active { from: step, until: (p.window > 0).then_some(step + p.window) };
                    let mut detail = String::new();
                    if let Effect::Restate { instruction } = &p.effect {
                        detail = instruction.replace("{instruction}", &self.told);
                        self.instruction = Some(detail.clone());
                    }
                    self.events.push(Event { step, case: p.case.clone(), event: "start".into(), detail });
                }
                _ => {}
            }
        }
    }

    /// The policy's observation, as the active perturbations change it.
    pub fn observe(&mut self, obs: &mut Observation) {
        if let Some(instruction) = &self.instruction {
            obs.instruction = instruction.clone();
        }
        let Runtime { items, rng, frozen, .. } = self;
        let active = items.iter().filter(|(_, phase)| matches!(phase, Phase::Active { .. }));
        for (p, _) in active {
            match p.effect {
                Effect::Blackout => obs.images.values_mut().for_each(|i| i.data.fill(0)),
                Effect::Exposure { gain } => {
                    obs.images.values_mut().for_each(|i| i.data.iter_mut().for_each(|v| *v = (*v as f32 * gain) as u8))
                }
                Effect::Degrade { gain, sigma } => {
                    for image in obs.images.values_mut() {
                        for v in image.data.iter_mut() {
                            *v = (f64::from(*v) * gain + sigma * normal(rng)).clamp(0.0, 255.0) as u8;
                        }
                    }
                }
                Effect::Shift { divisor } => obs.images.values_mut().for_each(|i| *i = shifted(i, divisor)),
                Effect::Calibration { offset } => {
                    for k in 0..3 {
                        obs.state.eef_pos[k] += offset[k];
                        if let Some(q) = obs.state.joint_pos.get_mut(k) {
                            *q += offset[k];
                        }
                    }
                }
                Effect::FreezeFrames => match frozen {
                    Some(images) => obs.images = images.clone(),
                    None => *frozen = Some(obs.images.clone()),
                },
                Effect::HoldArm | Effect::RepeatCommand | Effect::Takeover { .. } | Effect::Restate { .. } => {}
            }
        }
    }

    /// The action the controller gets for the policy's `action` at this step.
    pub fn act(&mut self, action: [f64; 7]) -> [f64; 7] {
        let mut applied = action;
        for (effect, _) in self.active() {
            if let Effect::Takeover { action } = effect {
                applied = *action;
            }
        }
        if let Some(last) = self.last_action {
            for (effect, from) in self.active() {
                match effect {
                    Effect::HoldArm => applied[..6].copy_from_slice(&last[..6]),
                    Effect::RepeatCommand if from == self.step => applied = last,
                    _ => {}
                }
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

/// A standard normal draw (Box–Muller).
fn normal(rng: &mut impl Rng) -> f64 {
    let u: f64 = 1.0 - rng.r#gen::<f64>();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * rng.r#gen::<f64>()).cos()
}

/// `image`'s content moved up and left by `max(1, size / divisor)` pixels, wrapping round.
fn shifted(image: &RgbImage, divisor: usize) -> RgbImage {
    let (w, h) = (image.width, image.height);
    let s = (w / divisor).max(1);
    let mut data = vec![0; image.data.len()];
    for r in 0..h {
        for c in 0..w {
            let from = (((r + s) % h) * w + (c + s) % w) * 3;
            data[(r * w + c) * 3..][..3].copy_from_slice(&image.data[from..from + 3]);
        }
    }
    RgbImage { width: w, height: h, data }
}

#[cfg(test)]
mod tests {
    use super::*;
    use libero_interface::Proprio;

    fn obs(step: u32, shade: u8) -> Observation {
        let image = RgbImage { width: 1, height: 1, data: vec![shade; 3] };
        Observation {
            step,
            images: [("agentview".to_string(), image)].into(),
            state: Proprio::default(),
            instruction: "put the bowl on the plate".into(),
            tracks: None,
            world: None,
        }
    }

    /// Twelve policy steps: the image of step `t` has every value `10 t + 10`, its action every
    /// value `t`. What the policy saw and was told, what the controller got, and the events.
    fn drive(perturbation: &Perturbation) -> (Vec<u8>, Vec<[f64; 7]>, Vec<String>, Vec<Event>) {
        let mut rt = Runtime::new(std::slice::from_ref(perturbation), 7, "put the bowl on the plate");
        let (mut seen, mut applied, mut told) = (Vec::new(), Vec::new(), Vec::new());
        for step in 0..12 {
            rt.before_step(step);
            let mut o = obs(step, 10 * step as u8 + 10);
            rt.observe(&mut o);
            seen.push(o.images["agentview"].data[0]);
            told.push(o.instruction);
            applied.push(rt.act([step as f64; 7]));
        }
        (seen, applied, told, rt.take_events())
    }

    fn perturbation(effect: Effect) -> Perturbation {
        Perturbation { case: "D".into(), trigger: Trigger::Step(3), window: 4, effect }
    }

    fn steps(events: &[Event]) -> Vec<(u32, &str)> {
        events.iter().map(|e| (e.step, e.event.as_str())).collect()
    }

    #[test]
    fn images_go_black_darken_or_freeze_for_the_window_only() {
        let (seen, applied, _, events) = drive(&perturbation(Effect::Blackout));
        assert_eq!(seen, [10, 20, 30, 0, 0, 0, 0, 80, 90, 100, 110, 120]);
        assert!(applied.iter().enumerate().all(|(i, a)| a[0] == i as f64), "actions untouched");
        assert_eq!(steps(&events), [(3, "start"), (7, "end")]);
        let (seen, ..) = drive(&perturbation(Effect::Exposure { gain: 0.45 }));
        // 40 × 0.45 = 18.0, 50 × 0.45 = 22.5 → 22 (truncated, as NumPy's astype).
        assert_eq!(seen, [10, 20, 30, 18, 22, 27, 31, 80, 90, 100, 110, 120]);
        let (seen, ..) = drive(&perturbation(Effect::FreezeFrames));
        assert_eq!(seen, [10, 20, 30, 40, 40, 40, 40, 80, 90, 100, 110, 120]);
    }

    #[test]
    fn the_arm_holds_and_a_command_repeats_at_the_window_s_first_step() {
        let (seen, applied, _, _) = drive(&perturbation(Effect::HoldArm));
        assert_eq!(seen[3], 40, "images untouched");
        for (i, a) in applied.iter().enumerate() {
            let arm = if (3..7).contains(&i) { 2.0 } else { i as f64 };
            assert!(a[..6].iter().all(|v| *v == arm) && a[6] == i as f64, "step {i}: {a:?}");
        }
        let (_, applied, _, _) = drive(&perturbation(Effect::RepeatCommand));
        let firsts: Vec<f64> = applied.iter().map(|a| a[0]).collect();
        assert_eq!(firsts, [0.0, 1.0, 2.0, 2.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]);
        let nudge = [0.12, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let (_, applied, _, _) = drive(&perturbation(Effect::Takeover { action: nudge }));
        assert!(applied.iter().enumerate().all(|(i, a)| if (3..7).contains(&i) {
            *a == nudge
        } else {
            a[0] == i as f64
        }));
    }

    #[test]
    fn a_restatement_holds_from_its_step_and_is_recorded() {
        let said = "once more: put the bowl on the plate";
        let restate = Effect::Restate { instruction: "once more: {instruction}".into() };
        let p = Perturbation { case: "D21".into(), trigger: Trigger::Step(5), window: 0, effect: restate };
        let (_, _, told, events) = drive(&p);
        assert!(told[..5].iter().all(|t| t == "put the bowl on the plate") && told[5..].iter().all(|t| t == said));
        assert_eq!((events.len(), events[0].step, events[0].detail.as_str()), (1, 5, said));
        assert!(Perturbation { effect: Effect::Exposure { gain: f32::NAN }, ..p }.validate().is_err());
    }

    #[test]
    fn a_variations_file_carries_a_perturbation() {
        #[derive(serde::Deserialize)]
        struct File {
            variations: Vec<crate::task::Variation>,
        }
        let text = r#"variations = [{ perturbation = { case = "mine", trigger = { step = 20 }, window = 10, effect = { exposure = { gain = 0.5 } } } }]"#;
        let file: File = toml::from_str(text).unwrap();
        let [crate::task::Variation::Episode(crate::task::EpisodeVariation::Perturbation(p))] = &file.variations[..]
        else {
            panic!("{:?}", file.variations)
        };
        assert_eq!(
            (p.trigger.clone(), p.window, p.effect.clone()),
            (Trigger::Step(20), 10, Effect::Exposure { gain: 0.5 })
        );
        let hold = r#"variations = [{ perturbation = { case = "mine", trigger = { step = 20 }, window = 10, effect = "hold_arm" } }]"#;
        assert!(toml::from_str::<File>(hold).is_ok());
    }

    #[test]
    fn static_corruptions_act_from_the_first_observation() {
        let whole = |effect| Perturbation { case: "S".into(), trigger: Trigger::Step(0), window: 0, effect };
        let (seen, ..) = drive(&whole(Effect::Degrade { gain: 0.82, sigma: 12.0 }));
        assert!(seen.iter().enumerate().all(|(i, &v)| (f64::from(v) - 0.82 * (10.0 * i as f64 + 10.0)).abs() < 60.0));
        assert_eq!(
            drive(&whole(Effect::Degrade { gain: 0.82, sigma: 12.0 })).0,
            seen,
            "the same stream, the same noise"
        );
        assert!(seen.iter().enumerate().any(|(i, &v)| v != (0.82 * (10.0 * i as f64 + 10.0)) as u8), "noise drawn");

        // Rows 0..4 of a 4×4 image hold 0, 1, 2, 3 (upright); moved up and left by 4 / 4 = 1.
        let image = RgbImage {
            width: 4,
            height: 4,
            data: (0..16).flat_map(|p| [(p / 4) as u8 * 10 + (p % 4) as u8; 3]).collect(),
        };
        let moved = shifted(&image, 4);
        assert_eq!(moved.data[0], 11, "row 1, column 1 comes to the top left");
        assert_eq!(moved.data[(3 * 4 + 3) * 3], 0, "row 0, column 0 wraps to the bottom right");

        let mut rt = Runtime::new(&[whole(Effect::Calibration { offset: [0.006, -0.004, 0.003] })], 0, "x");
        rt.before_step(0);
        let mut o = obs(0, 0);
        o.state.joint_pos = vec![0.0; 7];
        rt.observe(&mut o);
        assert_eq!(o.state.eef_pos, [0.006, -0.004, 0.003]);
        assert_eq!(o.state.joint_pos, [0.006, -0.004, 0.003, 0.0, 0.0, 0.0, 0.0]);
        assert!(whole(Effect::Shift { divisor: 0 }).validate().is_err());
    }
}
