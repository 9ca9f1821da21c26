//! `libero_integral._native`: one environment for Python, on the core's one episode start
//! (`run::start`) and step. The Python faces, LIBERO's `OffScreenRenderEnv` and a Gymnasium
//! environment, are in `pysrc/libero_integral/`; they turn this module's plain values into NumPy
//! arrays.
//!
//! Bad input (an unknown task, a 6-D or NaN action, a wrong state vector) raises `ValueError`
//! with the command line's one-line message; missing data or a failed renderer raise
//! `RuntimeError`. Nothing panics across the boundary.

use std::collections::BTreeMap;
use std::sync::{Arc, mpsc};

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

/// An error on its way to Python: bad input (`ValueError`) or a broken installation or renderer
/// (`RuntimeError`). Plain data, so a worker thread can send it.
#[derive(Debug, Clone)]
enum Error {
    Bad(String),
    Broken(String),
}

fn bad(e: impl std::fmt::Display) -> Error {
    Error::Bad(e.to_string())
}

fn broken(e: impl std::fmt::Display) -> Error {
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

type Result<T> = std::result::Result<T, Error>;

fn data() -> Result<DataRoot> {
    DataRoot::locate().map_err(broken)
}

/// One observation as plain values (LIBERO's keys), turned into a dict by [`to_dict`].
#[derive(Debug, Clone, Default)]
struct Obs {
    images: Vec<(&'static str, Vec<u8>)>,
    vectors: Vec<(String, Vec<f64>)>,
    tracks: Option<String>,
}

fn to_dict<'py>(py: Python<'py>, obs: &Obs) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in &obs.images {
        d.set_item(*k, PyBytes::new(py, v))?;
    }
    // Little-endian float64 bytes: NumPy reads them without a Python float per value.
    for (k, v) in &obs.vectors {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        d.set_item(k, PyBytes::new(py, &bytes))?;
    }
    if let Some(t) = &obs.tracks {
        d.set_item("tracks", t)?;
    }
    Ok(d)
}

fn find_task(id: &str, suite: Option<&str>, embodiment: Option<&str>) -> Result<Task> {
    let data = data()?;
    let mut task = libero_core::task::select::find(&Registry::with_data(data.root()), id, suite).map_err(bad)?;
    if let Some(e) = embodiment {
        task.embodiment = e.to_string();
    }
    EmbodimentSpec::builtin(&task.embodiment).map_err(bad)?;
    Ok(task)
}

/// One task's environment: its compiled scene, stored init states, renderer and the episode.
struct Episode {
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

/// An object's pose in the gripper's frame, as robosuite's `obj_to_eef_pos`/`_quat` sensors give it
/// (`pose_in_A_to_pose_in_B(obj_pose, pose_inv(eef_pose))`); quaternions wxyz here, the rotation's
/// scalar part made non-negative as `transform_utils.mat2quat` does. robosuite takes that
/// quaternion from a float32 eigen-decomposition, so its values agree with these to about 1e-6.
fn in_gripper_frame(eef_pos: [f64; 3], eef: [f64; 4], pos: [f64; 3], quat: [f64; 4]) -> ([f64; 3], [f64; 4]) {
    let [w, x, y, z] = eef;
    let d = [pos[0] - eef_pos[0], pos[1] - eef_pos[1], pos[2] - eef_pos[2]];
    // R(eef)^T d, with R from the unit quaternion.
    let r = [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ];
    let rel_pos = [0, 1, 2].map(|i| r[0][i] * d[0] + r[1][i] * d[1] + r[2][i] * d[2]);
    // conj(eef) * quat.
    let [b0, b1, b2, b3] = quat;
    let (a0, a1, a2, a3) = (w, -x, -y, -z);
    let mut q = [
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    ];
    if q[0] < 0.0 {
        q = q.map(|c| -c);
    }
    (rel_pos, q)
}

impl Episode {
    fn new(
        task_id: &str,
        size: usize,
        cameras: Option<Vec<String>>,
        embodiment: Option<&str>,
        suite: Option<&str>,
        tracks: bool,
    ) -> Result<Self> {
        if !(1..=MAX_SIZE).contains(&size) {
            return Err(bad(format!("size {size}: images are 1 to {MAX_SIZE} pixels wide")));
        }
        let cameras = cameras.unwrap_or_else(|| CAMERAS.iter().map(|(c, _)| c.to_string()).collect());
        if let Some(c) = cameras.iter().find(|c| !CAMERAS.iter().any(|(n, _)| n == c)) {
            return Err(bad(format!("unknown camera '{c}' (cameras: agentview, wrist)")));
        }
        let task = find_task(task_id, suite, embodiment)?;
        let data = data()?;
        let (scene, states) = libero_core::run::load(&data, &task, size)
            .map_err(|e| if e.kind() == libero_core::error::ErrorKind::Scene { bad(&e) } else { broken(&e) })?;
        let env = SimEnv::new(Arc::new(scene));
        let renderer = if cameras.is_empty() { None } else { Some(Renderer::new(&env, size).map_err(broken)?) };
        let tracker = if tracks { Some(Tracker::new(&env, size).map_err(broken)?) } else { None };
        Ok(Episode { task, states, env, renderer, cameras, size, tracker, started: None, images: BTreeMap::new() })
    }

    fn render(&mut self) -> Result<()> {
        let Some(r) = self.renderer.as_mut() else { return Ok(()) };
        for cam in &self.cameras {
            self.images.insert(cam.clone(), r.render(&mut self.env, cam).map_err(broken)?);
        }
        Ok(())
    }

    fn observation(&self) -> Result<Obs> {
        let mut obs = Obs::default();
        for (cam, key) in CAMERAS {
            if let Some(img) = self.images.get(cam) {
                // As MuJoCo renders it (robosuite's images): OpenGL's bottom row first.
                let row = img.width * 3;
                let mut raw = Vec::with_capacity(img.data.len());
                for r in (0..img.height).rev() {
                    raw.extend_from_slice(&img.data[r * row..(r + 1) * row]);
                }
                obs.images.push((key, raw));
            }
        }
        let p = self.env.proprio();
        let xyzw = |q: [f64; 4]| vec![q[1], q[2], q[3], q[0]];
        let v = &mut obs.vectors;
        v.push(("robot0_joint_pos".into(), p.joint_pos.clone()));
        v.push(("robot0_joint_vel".into(), p.joint_vel.clone()));
        v.push(("robot0_gripper_qpos".into(), p.gripper_qpos.clone()));
        v.push(("robot0_gripper_qvel".into(), p.gripper_qvel.clone()));
        v.push(("robot0_eef_pos".into(), p.eef_pos.to_vec()));
        v.push(("robot0_eef_quat".into(), xyzw(p.eef_quat)));
        v.push(("robot0_joint_pos_cos".into(), p.joint_pos.iter().map(|q| q.cos()).collect()));
        v.push(("robot0_joint_pos_sin".into(), p.joint_pos.iter().map(|q| q.sin()).collect()));
        // robosuite's concatenation, in its key order.
        let proprio = [
            "robot0_joint_pos",
            "robot0_joint_pos_cos",
            "robot0_joint_pos_sin",
            "robot0_joint_vel",
            "robot0_eef_pos",
            "robot0_eef_quat",
            "robot0_gripper_qpos",
            "robot0_gripper_qvel",
        ]
        .iter()
        .flat_map(|k| v.iter().find(|(n, _)| n == k).map(|(_, x)| x.clone()).unwrap_or_default())
        .collect();
        v.push(("robot0_proprio-state".into(), proprio));
        let cs = &self.env.compiled;
        let data = self.env.data();
        let mut object_state = Vec::new();
        for (o, ix) in cs.scene.objects.iter().zip(&cs.index.objects).filter(|(o, _)| !o.is_fixture) {
            let q = data.xquat()[ix.body];
            let q = [q[0], q[1], q[2], q[3]];
            let pos = data.xpos()[ix.body].to_vec();
            let (rel_pos, rel_quat) = in_gripper_frame(p.eef_pos, p.eef_quat, [pos[0], pos[1], pos[2]], q);
            // LIBERO's `_create_obj_sensors`, in its order: pos, quat, to_eef_pos, to_eef_quat.
            for (suffix, value) in [
                ("pos", pos),
                ("quat", xyzw(q)),
                ("to_robot0_eef_pos", rel_pos.to_vec()),
                ("to_robot0_eef_quat", xyzw(rel_quat)),
            ] {
                object_state.extend(&value);
                v.push((format!("{}_{suffix}", o.name), value));
            }
        }
        v.push(("object-state".into(), object_state));
        if let Some(t) = &self.tracker {
            let tracks = t.observe(&self.env).map_err(broken)?;
            obs.tracks = Some(serde_json::to_string(&tracks).map_err(broken)?);
        }
        Ok(obs)
    }

    fn start(&mut self, init: usize, state: Option<Vec<f64>>, seed: u64, variant: usize) -> Result<Obs> {
        let given;
        let (states, init) = match state {
            Some(row) => {
                if row.len() != self.states.cols {
                    return Err(bad(format!(
                        "set_init_state: a state of {} numbers, but this task's states have {} ([time, qpos, qvel])",
                        row.len(),
                        self.states.cols
                    )));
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
        let started = libero_core::run::start(&mut self.env, states, &self.task, &how)
            .map_err(|e| if e.kind() == libero_core::error::ErrorKind::Data { broken(&e) } else { bad(&e) })?;
        if let Some(r) = self.renderer.as_mut() {
            r.set_agentview_noise(started.agentview_noise);
        }
        if let Some(t) = self.tracker.as_mut() {
            t.anchor_grid(&self.env).map_err(broken)?;
        }
        self.started = Some(started);
        self.render()?;
        self.observation()
    }

    fn step(&mut self, action: &[f64]) -> Result<(Obs, bool)> {
        if self.started.is_none() {
            return Err(bad("step before the episode started: call reset (or set_init_state) first"));
        }
        let (renderer, cameras, images) = (&mut self.renderer, &self.cameras, &mut self.images);
        let mut render_err = None;
        let stepped = self.env.step(action, |e| {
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
        Ok((self.observation()?, self.success()))
    }

    fn success(&self) -> bool {
        let cs = &self.env.compiled;
        predicates::State { cs, data: self.env.data() }.all(&cs.scene.problem.goal)
    }
}

/// One task's environment for Python.
#[pyclass(unsendable, module = "libero_integral._native")]
pub struct Env(Episode);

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
    /// stream `seed` and variant-pool entry `variant`; returns the first observation.
    #[pyo3(signature = (init=0, state=None, seed=0, variant=0))]
    fn start<'py>(
        &mut self,
        py: Python<'py>,
        init: usize,
        state: Option<Vec<f64>>,
        seed: u64,
        variant: usize,
    ) -> PyResult<Bound<'py, PyDict>> {
        let obs = self.0.start(init, state, seed, variant)?;
        to_dict(py, &obs)
    }

    /// One control step (25 physics substeps) with a 7-D action; returns the observation and
    /// whether the goal holds.
    fn step<'py>(&mut self, py: Python<'py>, action: Vec<f64>) -> PyResult<(Bound<'py, PyDict>, bool)> {
        let (obs, success) = self.0.step(&action)?;
        Ok((to_dict(py, &obs)?, success))
    }

    /// Whether every atom of the task's goal holds now (LIBERO's `_check_success`).
    fn check_success(&self) -> bool {
        self.0.success()
    }

    /// The task's stored init states, one row per state in LIBERO's layout.
    fn init_states(&self) -> PyResult<Vec<Vec<f64>>> {
        let s = &self.0.states;
        Ok((0..s.rows).map(|i| s.row(i).map(<[f64]>::to_vec).map_err(broken)).collect::<Result<_>>()?)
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

/// What a vector environment's worker is asked to do.
enum Command {
    Start { init: usize, seed: u64, variant: usize },
    Step(Vec<f64>),
}

/// A worker thread owning one [`Episode`] (its GL context is made on that thread).
struct Worker {
    commands: mpsc::Sender<Command>,
    replies: std::sync::Mutex<mpsc::Receiver<Result<(Obs, bool)>>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Several environments, each on a Rust worker thread: a command to each, then every reply,
/// with the GIL released while they run.
#[pyclass(module = "libero_integral._native")]
pub struct VecEnv {
    workers: Vec<Worker>,
    max_steps: Vec<u32>,
    instructions: Vec<String>,
    init_counts: Vec<usize>,
}

/// One environment's answer to a command: its observation and whether it succeeded.
type Reply<'py> = (Bound<'py, PyDict>, bool);

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (task_ids, size=256, cameras=None, embodiment=None, suite=None))]
    fn new(
        py: Python<'_>,
        task_ids: Vec<String>,
        size: usize,
        cameras: Option<Vec<String>>,
        embodiment: Option<String>,
        suite: Option<String>,
    ) -> PyResult<Self> {
        if task_ids.is_empty() {
            return Err(bad("a vector environment needs at least one task").into());
        }
        let mut workers = Vec::new();
        let mut ready = Vec::new();
        for id in &task_ids {
            let (commands, inbox) = mpsc::channel::<Command>();
            let (outbox, replies) = mpsc::channel();
            let (hello, welcome) = mpsc::channel::<Result<(u32, String, usize)>>();
            let (id, cameras, embodiment, suite) = (id.clone(), cameras.clone(), embodiment.clone(), suite.clone());
            let thread = std::thread::spawn(move || {
                let mut episode = match Episode::new(&id, size, cameras, embodiment.as_deref(), suite.as_deref(), false)
                {
                    Ok(e) => e,
                    Err(e) => {
                        let _ = hello.send(Err(e));
                        return;
                    }
                };
                let _ = hello.send(Ok((
                    episode.task.max_steps,
                    episode.task.paraphrase().unwrap_or(&episode.env.scene().problem.language).to_string(),
                    episode.states.rows,
                )));
                for command in inbox {
                    let reply = match command {
                        Command::Start { init, seed, variant } => {
                            episode.start(init, None, seed, variant).map(|o| (o, false))
                        }
                        Command::Step(action) => episode.step(&action),
                    };
                    if outbox.send(reply).is_err() {
                        break;
                    }
                }
            });
            workers.push(Worker { commands, replies: std::sync::Mutex::new(replies), thread: Some(thread) });
            ready.push(welcome);
        }
        let hellos: Vec<Result<(u32, String, usize)>> = py.allow_threads(move || {
            ready.iter().map(|w| w.recv().unwrap_or_else(|_| Err(broken("a worker thread ended")))).collect()
        });
        let mut max_steps = Vec::new();
        let mut instructions = Vec::new();
        let mut init_counts = Vec::new();
        for h in hellos {
            let (m, i, n) = h?;
            max_steps.push(m);
            instructions.push(i);
            init_counts.push(n);
        }
        Ok(VecEnv { workers, max_steps, instructions, init_counts })
    }

    /// Per environment, `("start", init, seed, variant)`, `("step", action)` or `("hold", [])`
    /// (left as it is: an episode that ended and waits for a reset); returns each one's
    /// observation and success, `None` for those held.
    fn run<'py>(&mut self, py: Python<'py>, commands: Vec<(String, Vec<f64>)>) -> PyResult<Vec<Option<Reply<'py>>>> {
        if commands.len() != self.workers.len() {
            return Err(bad(format!("{} commands for {} environments", commands.len(), self.workers.len())).into());
        }
        let mut sent = Vec::new();
        for (w, (kind, args)) in self.workers.iter().zip(commands) {
            let command = match kind.as_str() {
                "start" => Command::Start {
                    init: args.first().copied().unwrap_or(0.0) as usize,
                    seed: args.get(1).copied().unwrap_or(0.0) as u64,
                    variant: args.get(2).copied().unwrap_or(0.0) as usize,
                },
                "step" => Command::Step(args),
                "hold" => {
                    sent.push(false);
                    continue;
                }
                other => return Err(bad(format!("unknown command '{other}'")).into()),
            };
            w.commands.send(command).map_err(|_| broken("a worker thread ended"))?;
            sent.push(true);
        }
        let workers = &self.workers;
        let replies: Vec<Option<Result<(Obs, bool)>>> = py.allow_threads(|| {
            workers
                .iter()
                .zip(&sent)
                .map(|(w, &sent)| {
                    sent.then(|| {
                        w.replies
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .recv()
                            .unwrap_or_else(|_| Err(broken("a worker thread ended")))
                    })
                })
                .collect()
        });
        replies
            .into_iter()
            .map(|r| {
                r.map(|r| {
                    let (o, s) = r?;
                    Ok((to_dict(py, &o)?, s))
                })
                .transpose()
            })
            .collect()
    }

    #[getter]
    fn max_steps(&self) -> Vec<u32> {
        self.max_steps.clone()
    }

    #[getter]
    fn instructions(&self) -> Vec<String> {
        self.instructions.clone()
    }

    /// How many stored init states each environment's task has.
    #[getter]
    fn init_counts(&self) -> Vec<usize> {
        self.init_counts.clone()
    }

    fn close(&mut self) {
        for mut w in self.workers.drain(..) {
            drop(w.commands);
            if let Some(t) = w.thread.take() {
                let _ = t.join();
            }
        }
    }
}

impl Drop for VecEnv {
    fn drop(&mut self) {
        self.close();
    }
}

/// The task ids of a suite selector (`libero_goal`, `plus:camera`, ...), as `tasks` lists them.
#[pyfunction]
fn task_ids(suite: &str) -> PyResult<Vec<String>> {
    let data = data()?;
    Ok(select(&Registry::with_data(data.root()), suite).map_err(bad)?.into_iter().map(|t| t.id).collect())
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
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_function(wrap_pyfunction!(task_ids, m)?)?;
    Ok(())
}
