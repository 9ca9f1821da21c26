//! `Env`: one task's environment for Python.

use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::episode::{Episode, Frame as Captured};
use crate::obs::to_dict;

/// One task's environment for Python.
#[pyclass(unsendable, module = "libero_integral._native")]
pub struct Env(Episode);

/// What the cameras saw at one observation, drawn by `Env.draw` when a script reads an image.
#[pyclass(frozen, module = "libero_integral._native")]
pub struct Frame(Captured);

#[pymethods]
impl Frame {
    /// The cameras it holds.
    #[getter]
    fn cameras(&self) -> Vec<String> {
        self.0.0.iter().map(|(c, _)| c.clone()).collect()
    }
}

#[pymethods]
impl Env {
    /// `task_id` as the command line names it; `size` the square image side; `cameras` a subset
    /// of `agentview`, `wrist`; `embodiment` to put the task on another robot; `suite` to look
    /// the id up in (a suite file); `tracks` to add the ground-truth tracks.
    #[new]
    #[pyo3(signature = (task_id, size=256, cameras=None, embodiment=None, suite=None, tracks=false))]
    fn new(
        task_id: &str,
        size: usize,
        cameras: Option<Vec<String>>,
        embodiment: Option<String>,
        suite: Option<String>,
        tracks: bool,
    ) -> PyResult<Self> {
        Ok(Env(Episode::new(task_id, size, cameras, embodiment.as_deref(), suite.as_deref(), tracks)?))
    }

    /// Starts an episode from stored init state `init`, or from `state` (a row in LIBERO's
    /// `[time, qpos, qvel]` layout, as LIBERO's `set_init_state` takes it), with the episode
    /// stream `seed` and variant-pool entry `variant`; returns the first observation (without
    /// images) and its [`Frame`].
    #[pyo3(signature = (init=0, state=None, seed=0, variant=0))]
    fn start<'py>(
        &mut self,
        py: Python<'py>,
        init: usize,
        state: Option<Vec<f64>>,
        seed: u64,
        variant: usize,
    ) -> PyResult<(Bound<'py, PyDict>, Frame)> {
        let obs = self.0.start(init, state, seed, variant)?;
        Ok((to_dict(py, &obs)?, Frame(self.0.frame.clone())))
    }

    /// One control step (25 physics substeps) with a 7-D action; returns the observation
    /// (without images), whether the goal holds, and the observation's [`Frame`].
    fn step<'py>(&mut self, py: Python<'py>, action: Vec<f64>) -> PyResult<(Bound<'py, PyDict>, bool, Frame)> {
        let (obs, success) = self.0.step(&action)?;
        Ok((to_dict(py, &obs)?, success, Frame(self.0.frame.clone())))
    }

    /// Camera `camera` (`agentview`, `wrist`) of `frame` as robosuite returns it (bottom row
    /// first, `size × size × 3` bytes): the image of that frame's moment, bit for bit the one
    /// drawn right away, whatever steps came since.
    fn draw<'py>(&mut self, py: Python<'py>, frame: &Frame, camera: &str) -> PyResult<Bound<'py, PyBytes>> {
        let image = self.0.draw(&frame.0, camera)?;
        Ok(PyBytes::new(py, &image))
    }

    /// Whether every atom of the task's goal holds now (LIBERO's `_check_success`).
    fn check_success(&self) -> bool {
        self.0.success()
    }

    /// The task's stored init states, one row per state in LIBERO's layout.
    fn init_states(&self) -> PyResult<Vec<Vec<f64>>> {
        Ok(crate::episode::rows(&self.0.states)?)
    }

    #[getter]
    fn task_id(&self) -> String {
        self.0.task.id.clone()
    }

    /// The instruction a policy receives (the episode's, once started: a variant may change it).
    #[getter]
    fn instruction(&self) -> String {
        let e = &self.0;
        e.started.as_ref().map_or_else(
            || e.task.paraphrase().unwrap_or(&e.env.scene().problem.language).to_string(),
            |s| s.info.instruction.clone(),
        )
    }

    /// LIBERO's `task.language`, what openpi's LIBERO client sends.
    #[getter]
    fn libero_language(&self) -> String {
        self.0.task.libero_language(&self.0.env.scene().problem.language)
    }

    #[getter]
    fn max_steps(&self) -> u32 {
        self.0.task.max_steps
    }

    #[getter]
    fn embodiment(&self) -> String {
        self.0.task.embodiment.clone()
    }

    #[getter]
    fn size(&self) -> usize {
        self.0.size
    }

    #[getter]
    fn cameras(&self) -> Vec<String> {
        self.0.cameras.clone()
    }
}
