//! Perturbations during an episode, as data (LIBERO-PRO 2.0's dynamic cases): a trigger, a
//! window, an effect and its restore. The episode loop asks the runtime at three places only —
//! before each policy step (triggers fire, windows end), on the policy's observation, and on the
//! action on its way to the controller — so a new perturbation is a new value, not a new branch
//! of the loop. Each start and end is an [`Event`] of the episode's record.
//!
//! Built so far: the observation path (frames frozen), the action path (commands dropped and the
//! previous one repeated), the language path (the instruction restated). Scene effects (teleports
//! with a collision check, occluders, obstacles, lights, the camera) are not built yet.

use libero_interface::Observation;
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
    /// The policy keeps seeing the images of the first observation of the window (D10's
    /// `drop_repeat_or_freeze_frames`, frozen); restored at the end: fresh frames again.
    FreezeFrames,
    /// Each command of the window is dropped with probability `p` (from the episode's stream)
    /// and the last command applied is repeated instead (D14's `command_drop_or_repeat`).
    DropCommands { p: f64 },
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
            Effect::DropCommands { p } if !(0.0..=1.0).contains(p) => {
                Err(format!("drop_commands: p {p} is outside 0..=1"))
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
    /// What it did (a dropped command's count at its end, ...).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub detail: String,
}

#[derive(Debug)]
enum Phase {
    Waiting,
    Active { until: Option<u32> },
    Done,
}

/// One episode's perturbations and what they have done.
pub struct Runtime {
    items: Vec<(Perturbation, Phase)>,
    rng: rand_chacha::ChaCha8Rng,
    events: Vec<Event>,
    frozen: Option<std::collections::BTreeMap<String, libero_interface::RgbImage>>,
    last_action: Option<[f64; 7]>,
    dropped: u32,
    /// The episode's instruction, and the one a restatement gave.
    told: String,
    instruction: Option<String>,
}

impl Runtime {
    /// `stream` is the episode's random stream: the same episode draws the same drops;
    /// `instruction` is what the policy is told.
    pub fn new(perturbations: &[Perturbation], stream: u64, instruction: &str) -> Self {
        Runtime {
            items: perturbations.iter().map(|p| (p.clone(), Phase::Waiting)).collect(),
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(stream ^ 0x7065_7274_7572_6232),
            events: Vec::new(),
            frozen: None,
            last_action: None,
            dropped: 0,
            told: instruction.to_string(),
            instruction: None,
        }
    }

    fn active(&self, pick: impl Fn(&Effect) -> bool) -> bool {
        self.items.iter().any(|(p, phase)| matches!(phase, Phase::Active { .. }) && pick(&p.effect))
    }

    /// Before policy step `step` (from 0): windows that have run out end, triggers due fire.
    pub fn before_step(&mut self, step: u32) {
        for i in 0..self.items.len() {
            let (p, phase) = &mut self.items[i];
            match phase {
                Phase::Active { until: Some(end) } if step >= *end => {
                    let detail = match p.effect {
                        Effect::DropCommands { .. } => format!("{} commands dropped", self.dropped),
                        _ => String::new(),
                    };
                    *phase = Phase::Done;
                    self.events.push(Event { step, case: p.case.clone(), event: "end".into(), detail });
                    match p.effect {
                        Effect::FreezeFrames => self.frozen = None,
                        Effect::DropCommands { .. } => self.dropped = 0,
                        Effect::Restate { .. } => {}
                    }
                }
                Phase::Waiting if matches!(p.trigger, Trigger::Step(at) if step >= at) => {
                    *phase = Phase::Active { until: (p.window > 0).then_some(step + p.window) };
                    let detail = match &p.effect {
                        Effect::Restate { instruction } => {
                            let said = instruction.replace("{instruction}", &self.told);
                            self.instruction = Some(said.clone());
                            said
                        }
                        _ => String::new(),
                    };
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
        if self.active(|e| matches!(e, Effect::FreezeFrames)) {
            match &self.frozen {
                Some(images) => obs.images = images.clone(),
                None => self.frozen = Some(obs.images.clone()),
            }
        }
    }

    /// The action the controller gets for the policy's `action`.
    pub fn act(&mut self, action: [f64; 7]) -> [f64; 7] {
        let p = self.items.iter().find_map(|(p, phase)| match (&p.effect, phase) {
            (Effect::DropCommands { p }, Phase::Active { .. }) => Some(*p),
            _ => None,
        });
        let applied = match (p, self.last_action) {
            (Some(p), Some(last)) if self.rng.gen_bool(p) => {
                self.dropped += 1;
                last
            }
            _ => action,
        };
        self.last_action = Some(applied);
        applied
    }

    /// The episode's events so far, in order (taken: a second call gives the later ones).
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use libero_interface::{Proprio, RgbImage};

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

    fn drive(perturbations: &[Perturbation], stream: u64) -> (Vec<u8>, Vec<[f64; 7]>, Vec<String>, Vec<Event>) {
        let mut rt = Runtime::new(perturbations, stream, "put the bowl on the plate");
        let (mut seen, mut applied, mut told) = (Vec::new(), Vec::new(), Vec::new());
        for step in 0..12 {
            rt.before_step(step);
            let mut o = obs(step, step as u8);
            rt.observe(&mut o);
            seen.push(o.images["agentview"].data[0]);
            told.push(o.instruction);
            applied.push(rt.act([step as f64; 7]));
        }
        (seen, applied, told, rt.take_events())
    }

    #[test]
    fn frames_freeze_for_the_window_then_run_again() {
        let p = Perturbation { case: "D10".into(), trigger: Trigger::Step(3), window: 4, effect: Effect::FreezeFrames };
        let (seen, applied, _, events) = drive(&[p], 0);
        assert_eq!(seen, [0, 1, 2, 3, 3, 3, 3, 7, 8, 9, 10, 11]);
        assert!(applied.iter().enumerate().all(|(i, a)| a[0] == i as f64), "actions untouched");
        assert_eq!(events.iter().map(|e| (e.step, e.event.as_str())).collect::<Vec<_>>(), [(3, "start"), (7, "end")]);
    }

    #[test]
    fn dropped_commands_repeat_the_last_applied_and_are_the_same_for_the_same_stream() {
        let p = Perturbation {
            case: "D14".into(),
            trigger: Trigger::Step(2),
            window: 6,
            effect: Effect::DropCommands { p: 0.5 },
        };
        let (_, applied, _, events) = drive(std::slice::from_ref(&p), 7);
        assert!(
            applied[..2].iter().enumerate().all(|(i, a)| a[0] == i as f64) && applied[8..].iter().all(|a| a[0] >= 8.0)
        );
        let dropped = (2..8).filter(|&i| applied[i][0] != i as f64).count();
        assert!(dropped > 0 && (2..8).all(|i| applied[i][0] == i as f64 || applied[i] == applied[i - 1]));
        assert_eq!(events[1].detail, format!("{dropped} commands dropped"));
        assert_eq!(drive(std::slice::from_ref(&p), 7).1, applied, "the same stream drops the same commands");
        assert_ne!(drive(&[p], 8).1, applied);
    }

    #[test]
    fn a_restatement_holds_from_its_step_and_is_recorded() {
        let said = "once more: put the bowl on the plate";
        let restate = Effect::Restate { instruction: "once more: {instruction}".into() };
        let p = Perturbation { case: "D21".into(), trigger: Trigger::Step(5), window: 0, effect: restate };
        let (_, _, told, events) = drive(std::slice::from_ref(&p), 0);
        assert!(told[..5].iter().all(|t| t == "put the bowl on the plate") && told[5..].iter().all(|t| t == said));
        assert_eq!((events.len(), events[0].step, events[0].detail.as_str()), (1, 5, said));
        assert!(Perturbation { effect: Effect::DropCommands { p: 2.0 }, ..p }.validate().is_err());
    }

    #[test]
    fn a_variations_file_carries_a_perturbation() {
        #[derive(serde::Deserialize)]
        struct File {
            variations: Vec<crate::task::Variation>,
        }
        let text = r#"variations = [{ perturbation = { case = "mine", trigger = { step = 20 }, window = 10, effect = { drop_commands = { p = 0.25 } } } }]"#;
        let file: File = toml::from_str(text).unwrap();
        let [crate::task::Variation::Episode(crate::task::EpisodeVariation::Perturbation(p))] = &file.variations[..]
        else {
            panic!("{:?}", file.variations)
        };
        assert_eq!(
            (p.trigger.clone(), p.window, p.effect.clone()),
            (Trigger::Step(20), 10, Effect::DropCommands { p: 0.25 })
        );
        let freeze = r#"variations = [{ perturbation = { case = "mine", trigger = { step = 20 }, window = 10, effect = "freeze_frames" } }]"#;
        assert!(toml::from_str::<File>(freeze).is_ok());
    }
}
