//! The floor of world models: every candidate's future is the frame it starts from, repeated
//! for each of its steps. A world model that does not beat it has learnt nothing of motion.

use libero_interface::{ActionChunk, Conditioning, Needs, Observation, PolicyError, Rollout, Simulator, WorldModel};

pub struct CopyLastFrame;

impl WorldModel for CopyLastFrame {
    fn predict(
        &mut self,
        obs: &Observation,
        candidates: &[ActionChunk],
        _: Conditioning,
        _: &Needs,
        _: Option<&mut dyn Simulator>,
    ) -> Result<Vec<Rollout>, PolicyError> {
        Ok(candidates
            .iter()
            .map(|c| Rollout {
                frames: obs
                    .images
                    .iter()
                    .map(|(view, img)| (view.clone(), vec![img.clone(); c.actions.len()]))
                    .collect(),
                ..Rollout::default()
            })
            .collect())
    }
}
