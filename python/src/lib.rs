//! `libero_integral._native`: environments for Python, on the core's one episode start
//! (`run::start`) and step: `episode` (one task's environment and its observation in LIBERO's
//! keys, `obs`), `env` (`Env`, one of them for Python) and `vec_env` (`VecEnv`, several on
//! Rust threads, driven by typed commands). The Python faces, LIBERO's `OffScreenRenderEnv` and a Gymnasium
//! environment, are in `pysrc/libero_integral/`; they turn this module's plain values into NumPy
//! arrays.
//!
//! Bad input (an unknown task, a 6-D or NaN action, a wrong state vector) raises `ValueError`
//! with the command line's one-line message; missing data or a failed renderer raise
//! `RuntimeError`. Nothing panics across the boundary.

mod env;
mod episode;
mod obs;
mod vec_env;

use libero_core::data::DataRoot;
use libero_core::task::Registry;
use libero_core::task::select::select;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// An error on its way to Python: bad input (`ValueError`) or a broken installation or renderer
/// (`RuntimeError`). Plain data, so a worker thread can send it.
#[derive(Debug, Clone)]
pub(crate) enum Error {
    Bad(String),
    Broken(String),
}

pub(crate) fn bad(e: impl std::fmt::Display) -> Error {
    Error::Bad(e.to_string())
}

pub(crate) fn broken(e: impl std::fmt::Display) -> Error {
    Error::Broken(e.to_string())
}

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        match e {
            Error::Bad(m) => PyValueError::new_err(m),
            Error::Broken(m) => PyRuntimeError::new_err(m),
        }
    }
}

pub(crate) type Result<T> = std::result::Result<T, Error>;

pub(crate) fn data() -> Result<DataRoot> {
    DataRoot::locate().map_err(broken)
}

/// The task ids of a suite selector (`libero_goal`, `plus:camera`, ...), as `tasks` lists them.
#[pyfunction]
fn task_ids(suite: &str) -> PyResult<Vec<String>> {
    let data = data()?;
    Ok(select(&Registry::with_data(data.root()), suite).map_err(bad)?.into_iter().map(|t| t.id).collect())
}

/// The data root (downloaded on first use): where LIBERO's files are, for `get_libero_path`.
#[pyfunction]
fn data_root() -> PyResult<String> {
    Ok(data()?.root().to_string_lossy().into_owned())
}

/// The tasks of a suite selector with the `task.language` LIBERO's benchmark gives each (what
/// `eval --policy ...?prompt=libero` sends) and the init-state file it reads (relative to the
/// data root): `(task_id, language, init_file)` in the suite's order.
#[pyfunction]
fn libero_tasks(suite: &str) -> PyResult<Vec<(String, String, String)>> {
    let data = data()?;
    let tasks = select(&Registry::with_data(data.root()), suite).map_err(bad)?;
    tasks
        .into_iter()
        .map(|t| {
            // Only the tasks whose text comes from their BDDL have it read, not thousands of files.
            let bddl = if t.libero_language_reads_bddl() {
                let file = data.file(&t.bddl).map_err(broken)?;
                libero_core::task::bddl::parse_file(&file).map_err(broken)?.language
            } else {
                String::new()
            };
            Ok((t.id.clone(), t.libero_language(&bddl), t.init_states.to_string_lossy().into_owned()))
        })
        .collect()
}

/// A task's stored init states, one row per state in LIBERO's `[time, qpos, qvel]` layout, read
/// from its file alone (no scene is built).
#[pyfunction]
#[pyo3(signature = (task_id, suite=None))]
fn init_states(task_id: &str, suite: Option<&str>) -> PyResult<Vec<Vec<f64>>> {
    let data = data()?;
    let task = episode::find_task(task_id, suite, None)?;
    let states = libero_core::run::start::load_states(&data, &task).map_err(broken)?;
    Ok(episode::rows(&states)?)
}

/// The episode stream `eval` gives episode `episode` of seed `seed` of a task: pass it to `seed`
/// (or `reset(seed=...)`) to replay an evaluation's episode.
#[pyfunction]
fn eval_stream(task_id: &str, seed: u64, episode: usize) -> u64 {
    libero_core::run::start::episode_seed(task_id, seed, episode)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(eval_stream, m)?)?;
    m.add_class::<env::Env>()?;
    m.add_class::<env::Frame>()?;
    m.add_class::<vec_env::VecEnv>()?;
    m.add_function(wrap_pyfunction!(task_ids, m)?)?;
    m.add_function(wrap_pyfunction!(data_root, m)?)?;
    m.add_function(wrap_pyfunction!(libero_tasks, m)?)?;
    m.add_function(wrap_pyfunction!(init_states, m)?)?;
    Ok(())
}
