//! `libero_integral._native`: one environment for Python, on the core's one episode start
//! (`run::start`) and step. The Python faces, LIBERO's `OffScreenRenderEnv` and a Gymnasium
//! environment, are in `pysrc/libero_integral/`; they turn this module's plain values into NumPy
//! arrays.
//!
//! Bad input (an unknown task, a 6-D or NaN action, a wrong state vector) raises `ValueError`
//! with the command line's one-line message; missing data or a failed renderer raise
//! `RuntimeError`. Nothing panics across the boundary.

use std::collections::BTreeMap;
use std::sync::Arc;

use libero_core::data::DataRoot;
use libero_core::observe::camera::Renderer;
use libero_core::observe::tracks::Tracker;
use libero_core::run::{Start, Started};
use libero_core::scene::EmbodimentSpec;
use libero_core::sim::{Env as SimEnv, EnvError, InitStates, predicates};
use libero_core::task::select::select;
use libero_core::task::{Registry, Task};
use libero_interface::RgbImage;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

/// Our camera names and LIBERO's observation keys for them.
const CAMERAS: [(&str, &str); 2] = [("agentview", "agentview_image"), ("wrist", "robot0_eye_in_hand_image")];
const MAX_SIZE: usize = 2048;

fn bad(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn broken(e: impl std::fmt::Display) -> PyErr {
    PyRuntimeError::new_err(e.to_string())
}

fn data() -> PyResult<DataRoot> {
    DataRoot::locate().map_err(broken)
}

fn find_task(id: &str, suite: Option<&str>, embodiment: Option<&str>) -> PyResult<Task> {
    let data = data()?;
    let registry = Registry::with_data(data.root());
    let mut task = match suite {
        Some(s) => select(&registry, s).map_err(bad)?.into_iter().find(|t| t.id == id).ok_or_else(|| bad(format!("unknown task '{id}' in suite '{s}'")))?,
        None => registry.task(id).map_err(bad)?,
    };
    if let Some(e) = embodiment {
        task.embodiment = e.to_string();
    }
    EmbodimentSpec::builtin(&task.embodiment).map_err(bad)?;
    Ok(task)
}

/// One task's environment: its compiled scene, stored init states, renderer and the episode.
#[pyclass(unsendable, module = "libero_integral._native")]
pub struct Env {
    task: Task,
    states: InitStates,
    env: SimEnv,
    renderer: Option<Renderer>,
    cameras: Vec<String>,
    size: usize,
    tracker: Option<Tracker>,
    started: Option<Started>,
    /// The cameras as rendered at the last step's observation substep.
    images: BTreeMap<String, RgbImage>,
}

impl Env {
    fn render(&mut self) -> PyResult<()> {
        let Some(r) = self.renderer.as_mut() else { return Ok(()) };
        for cam in &self.cameras {
            self.images.insert(cam.clone(), r.render(&mut self.env, cam).map_err(broken)?);
        }
        Ok(())
    }

    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let obs = PyDict::new(py);
        for (cam, key) in CAMERAS {
            if let Some(img) = self.images.get(cam) {
                // As MuJoCo renders it (robosuite's images): OpenGL's bottom row first.
                let row = img.width * 3;
                let mut raw = Vec::with_capacity(img.data.len());
                for r in (0..img.height).rev() {
                    raw.extend_from_slice(&img.data[r * row..(r + 1) * row]);
                }
                obs.set_item(key, PyBytes::new(py, &raw))?;
            }
        }
        let p = self.env.proprio();
        let xyzw = |q: [f64; 4]| vec![q[1], q[2], q[3], q[0]];
        obs.set_item("robot0_joint_pos", p.joint_pos.clone())?;
        obs.set_item("robot0_joint_vel", p.joint_vel.clone())?;
        obs.set_item("robot0_gripper_qpos", p.gripper_qpos.clone())?;
        obs.set_item("robot0_gripper_qvel", p.gripper_qvel.clone())?;
        obs.set_item("robot0_eef_pos", p.eef_pos.to_vec())?;
        obs.set_item("robot0_eef_quat", xyzw(p.eef_quat))?;
        let cs = &self.env.compiled;
        let data = self.env.data();
        for (o, ix) in cs.scene.objects.iter().zip(&cs.index.objects).filter(|(o, _)| !o.is_fixture) {
            let q = data.xquat()[ix.body];
            obs.set_item(format!("{}_pos", o.name), data.xpos()[ix.body].to_vec())?;
            obs.set_item(format!("{}_quat", o.name), xyzw([q[0], q[1], q[2], q[3]]))?;
        }
        if let Some(t) = &self.tracker {
            let tracks = t.observe(&self.env).map_err(broken)?;
            obs.set_item("tracks", serde_json::to_string(&tracks).map_err(broken)?)?;
        }
        Ok(obs)
    }
}

#[pymethods]
impl Env {
    /// `task_id` as the command line names it; `size` the square image side; `cameras` a subset
    /// of `agentview`, `wrist`; `embodiment` to put the task on another robot; `suite` to look
    /// the id up in (a suite file); `tracks` to add the ground-truth tracks.
    #[new]
    #[pyo3(signature = (task_id, size=256, cameras=None, embodiment=None, suite=None, tracks=false))]
    fn new(task_id: &str, size: usize, cameras: Option<Vec<String>>, embodiment: Option<String>, suite: Option<String>, tracks: bool) -> PyResult<Self> {
        if !(1..=MAX_SIZE).contains(&size) {
            return Err(bad(format!("size {size}: images are 1 to {MAX_SIZE} pixels wide")));
        }
        let cameras = cameras.unwrap_or_else(|| CAMERAS.iter().map(|(c, _)| c.to_string()).collect());
        if let Some(c) = cameras.iter().find(|c| !CAMERAS.iter().any(|(n, _)| n == c)) {
            return Err(bad(format!("unknown camera '{c}' (cameras: agentview, wrist)")));
        }
        let task = find_task(task_id, suite.as_deref(), embodiment.as_deref())?;
        let data = data()?;
        let (scene, states) = libero_core::run::load(&data, &task, size).map_err(|e| if e.kind() == libero_core::error::ErrorKind::Scene { bad(&e) } else { broken(&e) })?;
        let env = SimEnv::new(Arc::new(scene));
        let renderer = if cameras.is_empty() { None } else { Some(Renderer::new(&env, size).map_err(broken)?) };
        let tracker = if tracks { Some(Tracker::new(&env, size).map_err(broken)?) } else { None };
        Ok(Env { task, states, env, renderer, cameras, size, tracker, started: None, images: BTreeMap::new() })
    }

    /// Starts an episode from stored init state `init`, or from `state` (a row in LIBERO's
    /// `[time, qpos, qvel]` layout, as LIBERO's `set_init_state` takes it), with the episode
    /// stream `seed` and variant-pool entry `variant`; returns the first observation.
    #[pyo3(signature = (init=0, state=None, seed=0, variant=0))]
    fn start<'py>(&mut self, py: Python<'py>, init: usize, state: Option<Vec<f64>>, seed: u64, variant: usize) -> PyResult<Bound<'py, PyDict>> {
        let given;
        let (states, init) = match state {
            Some(row) => {
                if row.len() != self.states.cols {
                    return Err(bad(format!("set_init_state: a state of {} numbers, but this task's states have {} ([time, qpos, qvel])", row.len(), self.states.cols)));
                }
                given = InitStates::from_rows(&self.states.file, &[row]);
                (&given, 0)
            }
            None => (&self.states, init),
        };
        if init >= states.rows {
            return Err(bad(format!("init state {init} does not exist (the task has {})", states.rows)));
        }
        let how = Start { init, variant, stream: seed, ..Start::default() };
        let started = libero_core::run::start(&mut self.env, states, &self.task, &how).map_err(|e| if e.kind() == libero_core::error::ErrorKind::Data { broken(&e) } else { bad(&e) })?;
        if let Some(r) = self.renderer.as_mut() {
            r.set_agentview_noise(started.agentview_noise);
        }
        if let Some(t) = self.tracker.as_mut() {
            t.anchor_grid(&self.env).map_err(broken)?;
        }
        self.started = Some(started);
        self.render()?;
        self.observation(py)
    }

    /// One control step (25 physics substeps) with a 7-D action; returns the observation and
    /// whether the goal holds.
    fn step<'py>(&mut self, py: Python<'py>, action: Vec<f64>) -> PyResult<(Bound<'py, PyDict>, bool)> {
        if self.started.is_none() {
            return Err(bad("step before the episode started: call reset (or set_init_state) first"));
        }
        let (renderer, cameras, images) = (&mut self.renderer, &self.cameras, &mut self.images);
        let mut render_err = None;
        let stepped = self.env.step(&action, |e| {
            if let Some(r) = renderer.as_mut() {
                for cam in cameras {
                    match r.render(e, cam) {
                        Ok(img) => {
                            images.insert(cam.clone(), img);
                        }
                        Err(err) => render_err = Some(err),
                    }
                }
            }
        });
        match stepped {
            Err(e @ (EnvError::ActionDim(_) | EnvError::ActionNotFinite(_))) => return Err(bad(e)),
            Err(e) => return Err(broken(e)),
            Ok(()) => {}
        }
        if let Some(e) = render_err {
            return Err(broken(e));
        }
        let success = self.check_success();
        Ok((self.observation(py)?, success))
    }

    /// Whether every atom of the task's goal holds now (LIBERO's `_check_success`).
    fn check_success(&self) -> bool {
        let cs = &self.env.compiled;
        predicates::State { cs, data: self.env.data() }.all(&cs.scene.problem.goal)
    }

    /// The task's stored init states, one row per state in LIBERO's layout.
    fn init_states(&self) -> PyResult<Vec<Vec<f64>>> {
        (0..self.states.rows).map(|i| self.states.row(i).map(<[f64]>::to_vec).map_err(broken)).collect()
    }

    #[getter]
    fn task_id(&self) -> String {
        self.task.id.clone()
    }

    /// The instruction a policy receives (the episode's, once started: a variant may change it).
    #[getter]
    fn instruction(&self) -> String {
        self.started.as_ref().map_or_else(|| self.task.paraphrase().unwrap_or(&self.env.scene().problem.language).to_string(), |s| s.info.instruction.clone())
    }

    /// LIBERO's `task.language`, what openpi's LIBERO client sends.
    #[getter]
    fn libero_language(&self) -> String {
        self.task.libero_language(&self.env.scene().problem.language)
    }

    #[getter]
    fn max_steps(&self) -> u32 {
        self.task.max_steps
    }

    #[getter]
    fn embodiment(&self) -> String {
        self.task.embodiment.clone()
    }

    #[getter]
    fn size(&self) -> usize {
        self.size
    }

    #[getter]
    fn cameras(&self) -> Vec<String> {
        self.cameras.clone()
    }
}

/// The task ids of a suite selector (`libero_goal`, `plus:camera`, ...), as `tasks` lists them.
#[pyfunction]
fn task_ids(suite: &str) -> PyResult<Vec<String>> {
    let data = data()?;
    Ok(select(&Registry::with_data(data.root()), suite).map_err(bad)?.into_iter().map(|t| t.id).collect())
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_function(wrap_pyfunction!(task_ids, m)?)?;
    Ok(())
}
