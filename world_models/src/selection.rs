//! World-model-guided selection (TrAct and its ablations): each decision, the proposer offers K
//! candidate chunks, the world model predicts each one's outcome, the critic scores the
//! predictions, and the best-scored chunk is executed. Every stage is a trait object.

use libero_interface::{ActionChunk, Conditioning, Critic, Decision, Needs, Observation, Policy, PolicyError, SampleRequest, Simulator, TaskInfo, WorldModel};

pub struct Selection {
    pub proposer: Box<dyn Policy>,
    pub world_model: Box<dyn WorldModel>,
    pub critic: Box<dyn Critic>,
    pub request: SampleRequest,
    pub conditioning: Conditioning,
}

impl Selection {
    fn decide(&mut self, obs: &Observation, mut sim: Option<&mut dyn Simulator>) -> Result<ActionChunk, PolicyError> {
        let candidates = self.proposer.sample(obs, &self.request, reborrow(&mut sim))?;
        if candidates.is_empty() || candidates.iter().any(|c| c.actions.is_empty()) {
            return Err(PolicyError::Failed(format!("the proposer returned {} candidates, some empty", candidates.len())));
        }
        let want = self.critic.needs();
        let rollouts = self.world_model.predict(obs, &candidates, self.conditioning, &want, reborrow(&mut sim))?;
        if rollouts.len() != candidates.len() {
            return Err(PolicyError::Failed(format!("the world model predicted {} rollouts for {} candidates", rollouts.len(), candidates.len())));
        }
        let scores = self.critic.score(obs, &rollouts)?;
        if scores.len() != candidates.len() || scores.iter().any(|s| s.is_nan()) {
            return Err(PolicyError::Failed(format!("the critic returned {} scores (NaN included?) for {} candidates", scores.len(), candidates.len())));
        }
        // The first of equal scores, so ties do not depend on anything but order.
        let chosen = scores.iter().enumerate().fold(0, |best, (i, s)| if *s > scores[best] { i } else { best });
        self.proposer.executed(chosen);
        let mut chunk = candidates.into_iter().nth(chosen).expect("chosen is an index of the candidates");
        chunk.decision = Some(Decision { step: obs.step, scores, chosen });
        Ok(chunk)
    }
}

fn reborrow<'a>(sim: &'a mut Option<&mut dyn Simulator>) -> Option<&'a mut dyn Simulator> {
    match sim {
        Some(s) => Some(&mut **s),
        None => None,
    }
}

impl Policy for Selection {
    /// The proposer's inputs, and the simulator, which the episode offers to every selection
    /// loop (only the oracle stand-ins use it; remote stages ignore it).
    fn needs(&self) -> Needs {
        Needs { simulator: true, ..self.proposer.needs() }
    }

    fn connect(&mut self) -> Result<(), PolicyError> {
        self.proposer.connect()?;
        self.world_model.connect()?;
        self.critic.connect()
    }

    fn reset(&mut self, task: &TaskInfo, seed: u64) -> Result<(), PolicyError> {
        self.proposer.reset(task, seed)?;
        self.world_model.reset(task, seed)?;
        self.critic.reset(task, seed)
    }

    fn act(&mut self, obs: &Observation) -> Result<ActionChunk, PolicyError> {
        self.decide(obs, None)
    }

    fn act_with(&mut self, obs: &Observation, sim: &mut dyn Simulator) -> Result<ActionChunk, PolicyError> {
        self.decide(obs, Some(sim))
    }
}
