//! A world model and a critic served over openpi's framing (metadata frame first, one msgpack
//! request and response per call, text frame = traceback). The requests carry the policy
//! request's entries (`observation/image`, `observation/wrist_image`, `observation/state`,
//! `prompt`) plus, for the world model, `conditioning` (`"tracks"` or `"actions"`) and
//! either `candidates/actions` (K×H×7 `<f4`) or `candidates/tracks/agentview` and
//! `candidates/tracks/wrist` (K×N×H×2 `<f4`, pixels of the 224² images as sent). The world
//! model answers `frames/agentview` and `frames/wrist`: K×T×h×w×3 `|u1` in the orientation of
//! the images it was sent. The critic is sent those frames (224², K×T×224×224×3) and answers
//! `scores`: K numbers, higher is better.

use libero_interface::{
    ActionChunk, Conditioning, Critic, Needs, Observation, PolicyError, RgbImage, Rollout, Simulator, TaskInfo, View,
    WorldModel,
};
use libero_policies::openpi::wire::{self, NdArray};
use libero_policies::openpi::{self, Connection, Remote, failed};
use rmpv::Value;

/// Each view's name and its keys on the wire (PROTOCOLS.md): the proposer's tracks sent, the
/// world model's frames received.
const VIEWS: [(&str, &str, &str); 2] = [
    (View::Agentview.name(), "candidates/tracks/agentview", "frames/agentview"),
    (View::Wrist.name(), "candidates/tracks/wrist", "frames/wrist"),
];

/// Both cameras at LIBERO's 256², as openpi's client renders them: what remote stages are sent
/// of the observation, and what the remote critic reads of rollouts.
fn openpi_observation() -> Needs {
    Needs { cameras: View::all_names(), image_size: openpi::RENDER_SIZE, ..Needs::default() }
}

/// The connection and prompt both remote models keep.
struct Client {
    remote: Remote,
    connection: Connection,
    prompt: String,
}

impl Client {
    fn new(remote: Remote, worker: usize) -> Result<Self, PolicyError> {
        Ok(Client { connection: remote.connect(worker)?, remote, prompt: String::new() })
    }

    fn reset(&mut self, task: &TaskInfo) -> Result<(), PolicyError> {
        self.prompt = self.remote.prompt_for(task);
        Ok(self.connection.ensure_connected()?)
    }

    fn call(&mut self, obs: &Observation, extra: Vec<(&'static str, Value)>) -> Result<Value, PolicyError> {
        let mut entries = openpi::observation_entries(obs, &self.prompt)?;
        entries.extend(extra);
        Ok(self.connection.request(&wire::map(entries))?)
    }

    /// A reply that does not have what the protocol asks for.
    fn error(&self, what: impl std::fmt::Display) -> PolicyError {
        PolicyError::BadReply(format!("{}: {what}", self.connection.url()))
    }
}

pub struct RemoteWorldModel {
    client: Client,
    clip: Option<(usize, usize)>,
}

impl RemoteWorldModel {
    pub fn new(remote: Remote, worker: usize) -> Result<Self, PolicyError> {
        Ok(RemoteWorldModel { client: Client::new(remote, worker)?, clip: None })
    }

    /// Offline (`wm-eval`), the clip the next requests are about: `clip/episode` (the dataset's
    /// episode index) and `clip/frame` (its first frame), for a server that caches by clip or
    /// looks the clip up (the test server's true-future mode).
    pub fn set_clip(&mut self, episode: usize, frame: usize) {
        self.clip = Some((episode, frame));
    }
}

impl WorldModel for RemoteWorldModel {
    fn connect(&mut self) -> Result<(), PolicyError> {
        Ok(self.client.connection.ensure_connected()?)
    }

    fn observes(&self) -> Needs {
        openpi_observation()
    }

    fn reset(&mut self, task: &TaskInfo, _: u64) -> Result<(), PolicyError> {
        self.client.reset(task)
    }

    fn predict(
        &mut self,
        obs: &Observation,
        candidates: &[ActionChunk],
        conditioning: Conditioning,
        _: &Needs,
        _: Option<&mut dyn Simulator>,
    ) -> Result<Vec<Rollout>, PolicyError> {
        let k = candidates.len();
        let mut extra = vec![];
        if let Some((episode, frame)) = self.clip {
            extra.push(("clip/episode", Value::from(episode as u64)));
            extra.push(("clip/frame", Value::from(frame as u64)));
        }
        extra.push(("conditioning", Value::from(conditioning.name())));
        match conditioning {
            Conditioning::Actions => {
                let h = candidates.iter().map(|c| c.actions.len()).min().unwrap_or(0);
                let flat: Vec<f64> = candidates.iter().flat_map(|c| c.actions[..h].iter().flatten().copied()).collect();
                extra.push(("candidates/actions", NdArray::f32(vec![k, h, 7], &flat).to_value()));
            }
            Conditioning::Tracks => {
                for (view, key, _) in VIEWS {
                    let per: Vec<&Vec<Vec<[f64; 2]>>> = candidates
                        .iter()
                        .map(|c| c.tracks.as_ref().and_then(|t| t.get(view)))
                        .collect::<Option<_>>()
                        .ok_or_else(|| failed(format!("conditioning on tracks needs {view} tracks from the proposer (a VLAT-style policy); use condition=actions otherwise")))?;
                    let n = per[0].len();
                    let h = per.iter().flat_map(|v| v.iter().map(Vec::len)).min().unwrap_or(0);
                    if per.iter().any(|v| v.len() != n) {
                        return Err(failed(format!("the candidates' {view} tracks have different numbers of points")));
                    }
                    let flat: Vec<f64> = per
                        .iter()
                        .flat_map(|v| {
                            v.iter().flat_map(|track| {
                                track[..h].iter().flat_map(|p| openpi::to_model_pixel(*p, openpi::RENDER_SIZE))
                            })
                        })
                        .collect();
                    extra.push((key, NdArray::f32(vec![k, n, h, 2], &flat).to_value()));
                }
            }
        }
        let response = self.client.call(obs, extra)?;
        let mut rollouts = vec![Rollout::default(); k];
        for (view, _, key) in VIEWS {
            if wire::get(&response, key).is_none() {
                continue;
            }
            let a = wire::array(&response, key).map_err(|e| self.client.error(e))?;
            let [kk, t, h, w, 3] = a.shape[..] else {
                return Err(self.client.error(format!("'{key}' has shape {:?}, expected [K, T, H, W, 3]", a.shape)));
            };
            if kk != k || a.dtype != "|u1" {
                return Err(self
                    .client
                    .error(format!("'{key}' is {}{:?}, expected |u1 with {k} candidates", a.dtype, a.shape)));
            }
            for (i, r) in rollouts.iter_mut().enumerate() {
                let frames = (0..t).map(|s| {
                    let at = ((i * t + s) * h * w * 3)..((i * t + s + 1) * h * w * 3);
                    RgbImage { width: w, height: h, data: a.data[at].to_vec() }.mirrored()
                });
                r.frames.insert(view.to_string(), frames.collect());
            }
        }
        Ok(rollouts)
    }
}

pub struct RemoteCritic(Client);

impl RemoteCritic {
    pub fn new(remote: Remote, worker: usize) -> Result<Self, PolicyError> {
        Ok(RemoteCritic(Client::new(remote, worker)?))
    }
}

impl Critic for RemoteCritic {
    fn connect(&mut self) -> Result<(), PolicyError> {
        Ok(self.0.connection.ensure_connected()?)
    }

    fn needs(&self) -> Needs {
        openpi_observation()
    }

    fn observes(&self) -> Needs {
        openpi_observation()
    }

    fn reset(&mut self, task: &TaskInfo, _: u64) -> Result<(), PolicyError> {
        self.0.reset(task)
    }

    fn score(&mut self, obs: &Observation, rollouts: &[Rollout]) -> Result<Vec<f64>, PolicyError> {
        let mut extra = vec![];
        for (view, _, key) in VIEWS {
            let t = rollouts.iter().map(|r| r.frames.get(view).map_or(0, Vec::len)).min().unwrap_or(0);
            if t == 0 {
                continue;
            }
            let mut data = Vec::new();
            for r in rollouts {
                for f in &r.frames[view][..t] {
                    data.extend(openpi::to_model_image(f).data);
                }
            }
            let (s, k) = (openpi::MODEL_SIZE, rollouts.len());
            extra.push((key, NdArray::u8(vec![k, t, s, s, 3], data).to_value()));
        }
        if extra.is_empty() {
            return Err(failed("the remote critic needs predicted frames, and the world model predicted none"));
        }
        let response = self.0.call(obs, extra)?;
        let scores = wire::array(&response, "scores").and_then(|a| a.to_f64()).map_err(|e| self.0.error(e))?;
        if scores.len() != rollouts.len() {
            return Err(self.0.error(format!("{} scores for {} candidates", scores.len(), rollouts.len())));
        }
        Ok(scores)
    }
}
