//! The episode's simulator lent to an oracle (a selection policy's world model): steps taken from
//! the decision's state, observed as the episode observes, and rewound bit for bit.

use std::collections::BTreeMap;

use libero_interface::{Needs, Observation, PolicyError, RgbImage, Simulator};

use crate::observe::camera::Renderer;
use crate::observe::noise::EpisodeNoise;
use crate::observe::tracks::Tracker;
use crate::sim::{Checkpoint, Env};

/// The largest frames an oracle renders, and so the least offscreen buffer a run lending its
/// simulator allocates: LIBERO's 256² camera images, which remote critics and `score=` read.
pub(crate) const ORACLE_SIZE: usize = 256;

/// The episode's simulator as an oracle sees it: steps taken from the decision's state, which
/// [`Simulator::rewind`] (and the episode, once the policy has answered) restores bit for bit.
pub(crate) struct Sandbox<'a> {
    pub(crate) env: &'a mut Env,
    pub(crate) start: Checkpoint,
    pub(crate) tools: &'a mut SandboxTools,
}

/// Kept across decisions: a GL context is costly to create.
pub(crate) struct SandboxTools {
    pub(crate) renderer: Option<Renderer>,
    pub(crate) tracker: Tracker,
    pub(crate) agentview_noise: Option<EpisodeNoise>,
}

/// Renders `cameras` into `images`; a failure is kept in `err`.
pub(crate) fn render_cameras(
    renderer: Option<&mut Renderer>,
    env: &mut Env,
    cameras: &[String],
    images: &mut BTreeMap<String, RgbImage>,
    err: &mut Option<String>,
) {
    let Some(r) = renderer else { return };
    for c in cameras {
        match r.render(env, c) {
            Ok(img) => {
                images.insert(c.clone(), img);
            }
            Err(e) => *err = Some(e.to_string()),
        }
    }
}

impl Simulator for Sandbox<'_> {
    fn step(&mut self, action: &[f64; 7], needs: &Needs) -> Result<Observation, PolicyError> {
        let failed = |e: String| PolicyError::Simulator(format!("simulator: {e}"));
        if !needs.cameras.is_empty() && self.tools.renderer.as_ref().is_none_or(|r| r.size() != needs.image_size) {
            let mut renderer = Renderer::new(self.env, needs.image_size).map_err(|e| failed(e.to_string()))?;
            renderer.set_agentview_noise(self.tools.agentview_noise);
            self.tools.renderer = Some(renderer);
        }
        let mut images = BTreeMap::new();
        let mut render_err = None;
        let renderer = &mut self.tools.renderer;
        self.env
            .step(action, |e| render_cameras(renderer.as_mut(), e, &needs.cameras, &mut images, &mut render_err))
            .map_err(|e| failed(e.to_string()))?;
        if let Some(e) = render_err {
            return Err(failed(e));
        }
        let tracks = needs
            .tracks
            .then(|| self.tools.tracker.observe(self.env))
            .transpose()
            .map_err(|e| failed(e.to_string()))?;
        Ok(Observation {
            step: 0,
            images,
            state: self.env.proprio().clone(),
            instruction: String::new(),
            tracks,
            world: needs.privileged.then(|| crate::observe::world::snapshot(self.env)),
        })
    }

    fn rewind(&mut self) -> Result<(), PolicyError> {
        self.env.restore(&self.start);
        Ok(())
    }
}
