//! What a worker keeps from one task to the next: compiled scenes shared by every worker on a
//! task of that scene, and a worker's environment and renderers (their meshes and textures
//! uploaded) kept while its next task has the same scene.
//!
//! A scene is its BDDL, robot and scene variations. LIBERO-Plus's camera, robot-init and
//! sensor-noise tasks are episode variations of their base task (the same BDDL, the same
//! scene), so a campaign over thousands of them compiles and uploads a few dozen scenes. An
//! episode variation writes only into the environment's own model copy, and every reset
//! restores what variations change ([`crate::sim::Env`]), so a kept environment starts the next
//! task's episode as a new one would.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock, Weak};
use std::time::Instant;

use crate::data::DataRoot;
use crate::error::{EpisodeError, ErrorKind};
use crate::observe::camera::Renderer;
use crate::run::start;
use crate::sim::{CompiledScene, Env, InitStates};
use crate::task::Task;

/// What a compiled scene is made of: tasks that agree on it share one.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct SceneKey(String);

impl SceneKey {
    pub fn of(task: &Task) -> SceneKey {
        SceneKey(format!("{}|{}|{:?}", task.bddl.display(), task.embodiment, task.scene_variations))
    }
}

type Loaded = Result<Arc<CompiledScene>, EpisodeError>;

/// Compiled scenes shared by the workers; a scene is kept only as long as a worker holds it, so
/// a run over many scenes keeps no more of them than it has workers.
pub struct SceneCache<'a> {
    data: &'a DataRoot,
    /// The largest image size any renderer of these scenes draws.
    offscreen: usize,
    scenes: Mutex<BTreeMap<SceneKey, Weak<OnceLock<Loaded>>>>,
}

impl<'a> SceneCache<'a> {
    pub fn new(data: &'a DataRoot, offscreen: usize) -> Self {
        SceneCache { data, offscreen, scenes: Mutex::new(BTreeMap::new()) }
    }

    fn get(&self, task: &Task, key: &SceneKey) -> Arc<OnceLock<Loaded>> {
        let cell = {
            let mut scenes = self.scenes.lock().unwrap();
            scenes.retain(|_, w| w.strong_count() > 0);
            match scenes.get(key).and_then(Weak::upgrade) {
                Some(cell) => cell,
                None => {
                    let cell = Arc::new(OnceLock::new());
                    scenes.insert(key.clone(), Arc::downgrade(&cell));
                    cell
                }
            }
        };
        // A second worker on the same scene waits here for the first one's compile.
        cell.get_or_init(|| {
            let scene = start::load_scene(self.data, task, self.offscreen)
                .map_err(|e| EpisodeError::new(e.kind(), format!("cannot load the task: {e}")))?;
            Ok(Arc::new(scene))
        });
        cell
    }

    /// Makes `slot` ready for `task`: kept when it holds the task's scene (only another
    /// init-states file is loaded), else a new environment on the shared compiled scene. The
    /// time it takes is added to the slot's set-up time.
    pub fn prepare(&self, slot: &mut Option<Slot>, task: &Task) -> Result<(), EpisodeError> {
        let t0 = Instant::now();
        let key = SceneKey::of(task);
        let mut setup = slot.as_ref().map_or(0.0, |s| s.setup);
        if slot.as_ref().is_none_or(|s| s.key != key) {
            *slot = None;
            let cell = self.get(task, &key);
            let scene = cell.get().expect("the cache initializes the cell").clone()?;
            *slot = Some(Slot {
                key,
                env: Env::new(scene),
                renderers: [None, None],
                states: None,
                setup: 0.0,
                _scene: cell,
            });
        }
        let s = slot.as_mut().expect("slot was just filled");
        if s.states.as_ref().is_none_or(|(file, _)| *file != task.init_states) {
            let states = start::load_states(self.data, task)
                .map_err(|e| EpisodeError::new(e.kind(), format!("cannot load the task: {e}")))?;
            s.states = Some((task.init_states.clone(), states));
        }
        setup += t0.elapsed().as_secs_f64();
        s.setup = setup;
        Ok(())
    }
}

/// Which of a slot's renderers: the policy's images, or a recording's (a video, a dataset),
/// apart so that neither changes what the other draws (LIBERO-Plus's sensor noise is a stream).
#[derive(Debug, Clone, Copy)]
enum Role {
    Policy = 0,
    Recording = 1,
}

/// A worker's environment on one scene, its renderers and the task's init states.
pub struct Slot {
    key: SceneKey,
    pub env: Env,
    renderers: [Option<Renderer>; 2],
    states: Option<(PathBuf, InitStates)>,
    /// Set-up time not yet reported (it goes to the next [`Parts`]).
    setup: f64,
    /// Keeps the compiled scene in the shared cache while this worker is on it.
    _scene: Arc<OnceLock<Loaded>>,
}

/// A slot lent for an episode: the environment and the renderers asked for.
pub struct Parts<'s> {
    pub env: &'s mut Env,
    pub states: &'s InitStates,
    pub policy: Option<&'s mut Renderer>,
    pub recording: Option<&'s mut Renderer>,
    /// The set-up since the last episode's parts (scene, environment, renderers, init states),
    /// to report with this episode.
    pub setup_seconds: f64,
}

impl Slot {
    /// The environment with renderers of the sizes asked for (`None`: not needed), each made
    /// on first use and kept while the scene is.
    pub fn parts(&mut self, policy: Option<usize>, recording: Option<usize>) -> Result<Parts<'_>, EpisodeError> {
        let t0 = Instant::now();
        for (role, size) in [(Role::Policy, policy), (Role::Recording, recording)] {
            let Some(size) = size else { continue };
            let r = &mut self.renderers[role as usize];
            if r.as_ref().is_none_or(|r| r.size() != size) {
                *r = None;
                *r = Some(
                    Renderer::new(&self.env, size)
                        .map_err(|e| EpisodeError::new(ErrorKind::Internal, e.to_string()))?,
                );
            }
        }
        let setup_seconds = std::mem::take(&mut self.setup) + t0.elapsed().as_secs_f64();
        let [p, r] = &mut self.renderers;
        Ok(Parts {
            env: &mut self.env,
            states: &self.states.as_ref().expect("prepared for a task").1,
            policy: p.as_mut().filter(|_| policy.is_some()),
            recording: r.as_mut().filter(|_| recording.is_some()),
            setup_seconds,
        })
    }
}
