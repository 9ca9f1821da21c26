//! The oracle world model: each candidate is executed in the episode's own simulator from the
//! current state, and the real future is what it "predicts". With it, selection is as good as
//! the proposer and the critic allow: the ceiling of world-model-guided selection.

use libero_interface::{ActionChunk, Conditioning, Needs, Observation, PolicyError, Rollout, Simulator, WorldModel};

pub struct Oracle;

impl WorldModel for Oracle {
    /// Executes every candidate's actions (under either conditioning: a candidate's tracks are
    /// where its actions are meant to take the gripper, and the oracle knows where they do),
    /// rendering what `want` asks for after each step and keeping the final world state.
    fn predict(
        &mut self,
        _: &Observation,
        candidates: &[ActionChunk],
        _: Conditioning,
        want: &Needs,
        sim: Option<&mut dyn Simulator>,
    ) -> Result<Vec<Rollout>, PolicyError> {
        let sim =
            sim.ok_or_else(|| PolicyError::Failed("the oracle world model needs the episode's simulator".into()))?;
        let mut rollouts = Vec::with_capacity(candidates.len());
        for c in candidates {
            sim.rewind()?;
            let mut rollout = Rollout::default();
            for (i, a) in c.actions.iter().enumerate() {
                let last = i + 1 == c.actions.len();
                let needs = Needs { privileged: want.privileged && last, simulator: false, ..want.clone() };
                let seen = sim.step(a, &needs)?;
                for (view, img) in seen.images {
                    rollout.frames.entry(view).or_default().push(img);
                }
                if let Some(t) = seen.tracks {
                    t.append_to(rollout.tracks.get_or_insert_with(Default::default));
                }
                if last {
                    rollout.world = seen.world;
                }
            }
            rollouts.push(rollout);
        }
        sim.rewind()?;
        Ok(rollouts)
    }
}
