//! World-model-guided selection (TrAct and its ablations): each decision, the proposer offers K
//! candidate chunks, the world model predicts each one's outcome, the critic scores the
//! predictions, and the best-scored chunk is executed. Every stage is a trait object.

use libero_interface::{
    ActionChunk, Conditioning, Critic, Decision, Needs, Observation, Policy, PolicyError, PredictionScores, Rollout,
    SampleRequest, Simulator, TaskInfo, TrueFutures, WorldModel,
};
use libero_policies::openpi::RENDER_SIZE;

use crate::oracle::Oracle;
use crate::privileged;
use crate::scoring::{self, Score};

pub struct Selection {
    pub proposer: Box<dyn Policy>,
    pub world_model: Box<dyn WorldModel>,
    pub critic: Box<dyn Critic>,
    pub request: SampleRequest,
    pub conditioning: Conditioning,
    /// `score=`: the world model's predictions scored against the simulator's true futures.
    pub score: Option<Score>,
}

impl Selection {
    fn decide(&mut self, obs: &Observation, mut sim: Option<&mut dyn Simulator>) -> Result<ActionChunk, PolicyError> {
        if self.score.is_some() && sim.is_none() {
            return Err(PolicyError::Failed(
                "score= compares predictions with the simulator's future, and this caller lent no simulator".into(),
            ));
        }
        let candidates = self.proposer.sample(obs, &self.request, reborrow(&mut sim))?;
        if candidates.is_empty() || candidates.iter().any(|c| c.actions.is_empty()) {
            return Err(PolicyError::Failed(format!(
                "the proposer returned {} candidates, some empty",
                candidates.len()
            )));
        }
        let mut want = self.critic.needs();
        if self.score.is_some() {
            want = self.scored_views(want);
        }
        let rollouts = self.world_model.predict(obs, &candidates, self.conditioning, &want, reborrow(&mut sim))?;
        if rollouts.len() != candidates.len() {
            return Err(PolicyError::Failed(format!(
                "the world model predicted {} rollouts for {} candidates",
                rollouts.len(),
                candidates.len()
            )));
        }
        let scores = self.critic.score(obs, &rollouts)?;
        if scores.len() != candidates.len() || scores.iter().any(|s| s.is_nan()) {
            return Err(PolicyError::Failed(format!(
                "the critic returned {} scores (NaN included?) for {} candidates",
                scores.len(),
                candidates.len()
            )));
        }
        // The first of equal scores, so ties do not depend on anything but order.
        let chosen = Decision::argmax(&scores);
        let mut decision = Decision { step: obs.step, scores, chosen, ..Decision::default() };
        if let (Some(score), Some(sim)) = (self.score, sim) {
            self.score_decision(&mut decision, score, obs, &candidates, &rollouts, sim)?;
        }
        self.proposer.executed(chosen);
        let mut chunk = candidates.into_iter().nth(chosen).expect("chosen is an index of the candidates");
        chunk.decision = Some(decision);
        Ok(chunk)
    }

    /// What the critic reads, plus both views for scoring (at the critic's size where it reads
    /// frames, else at LIBERO's 256²) and the true state for the regret.
    fn scored_views(&self, want: Needs) -> Needs {
        let image_size = if want.cameras.is_empty() { RENDER_SIZE } else { want.image_size };
        Needs { cameras: scoring::VIEWS.map(String::from).to_vec(), image_size, ..want }
    }

    /// The scored candidates' true futures, from the simulator as the oracle world model gets
    /// them (and so rewound bit for bit before the episode goes on), compared with the
    /// predictions; with `score=all`, the critic over the true futures and their true progress.
    fn score_decision(
        &mut self,
        d: &mut Decision,
        score: Score,
        obs: &Observation,
        candidates: &[ActionChunk],
        rollouts: &[Rollout],
        sim: &mut dyn Simulator,
    ) -> Result<(), PolicyError> {
        let scored: Vec<usize> = match score {
            Score::Executed => vec![d.chosen],
            Score::All => (0..candidates.len()).collect(),
        };
        let picked: Vec<ActionChunk> = scored
            .iter()
            .map(|&i| ActionChunk { actions: candidates[i].actions.clone(), ..ActionChunk::default() })
            .collect();
        let want = Needs { privileged: true, ..self.scored_views(self.critic.needs()) };
        let truths = Oracle.predict(obs, &picked, self.conditioning, &want, Some(sim))?;
        for (&i, truth) in scored.iter().zip(&truths) {
            let views = scoring::score_views(&rollouts[i].frames, &truth.frames)
                .map_err(|e| PolicyError::Failed(format!("scoring candidate {i}'s predicted frames: {e}")))?;
            d.predictions.push(PredictionScores { candidate: i, views });
        }
        if score == Score::All {
            let scores = self.critic.score(obs, &truths)?;
            let progress = truths.iter().map(|t| t.world.as_ref().map_or(f64::NAN, privileged::progress)).collect();
            d.truth = Some(TrueFutures { scores, progress });
        }
        Ok(())
    }
}

fn reborrow<'a>(sim: &'a mut Option<&mut dyn Simulator>) -> Option<&'a mut dyn Simulator> {
    match sim {
        Some(s) => Some(&mut **s),
        None => None,
    }
}

impl Policy for Selection {
    /// The proposer's inputs, the cameras remote stages send when the proposer reads none, and
    /// the simulator, which the episode offers to every selection loop (only the oracle
    /// stand-ins and `score=` use it; remote stages ignore it).
    fn needs(&self) -> Needs {
        let mut needs = Needs { simulator: true, ..self.proposer.needs() };
        for stage in [self.world_model.observes(), self.critic.observes()] {
            if needs.cameras.is_empty() && !stage.cameras.is_empty() {
                (needs.cameras, needs.image_size) = (stage.cameras, stage.image_size);
            }
        }
        needs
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
