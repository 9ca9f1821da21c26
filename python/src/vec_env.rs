//! `VecEnv`: several environments, each on a Rust worker thread, driven by typed commands.

use std::sync::mpsc;

use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::episode::Episode;
use crate::obs::{Obs, to_dict};
use crate::{Result, bad, broken};

/// What a vector environment's worker is asked to do.
enum Command {
    Start { init: usize, seed: u64, variant: usize },
    Step(Vec<f64>),
}

impl Command {
    /// `("start", init, seed, variant)`, `("step", action)` or `("hold",)` (`None`: leave that
    /// environment as it is). The seed is a Python int read as a `u64`, so `eval_stream`'s
    /// 64-bit streams arrive whole.
    fn from_py(command: &Bound<'_, PyAny>) -> PyResult<Option<Command>> {
        let kind: String = command.get_item(0)?.extract()?;
        let arg = |i: usize| command.get_item(i);
        match kind.as_str() {
            "start" => Ok(Some(Command::Start {
                init: arg(1)?.extract()?,
                seed: arg(2)?.extract()?,
                variant: arg(3)?.extract()?,
            })),
            "step" => Ok(Some(Command::Step(arg(1)?.extract()?))),
            "hold" => Ok(None),
            other => Err(bad(format!("unknown command '{other}' (start, step or hold)")).into()),
        }
    }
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
                    // Batched observations carry every image: drawn here, on the worker's thread.
                    let reply = reply.and_then(|(mut o, s)| {
                        o.images = episode.images()?;
                        Ok((o, s))
                    });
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

    /// Per environment, `("start", init, seed, variant)`, `("step", action)` or `("hold",)`
    /// (left as it is: an episode that ended and waits for a reset); returns each one's
    /// observation and success, `None` for those held.
    fn run<'py>(&mut self, py: Python<'py>, commands: Vec<Bound<'py, PyAny>>) -> PyResult<Vec<Option<Reply<'py>>>> {
        if commands.len() != self.workers.len() {
            return Err(bad(format!("{} commands for {} environments", commands.len(), self.workers.len())).into());
        }
        let mut sent = Vec::new();
        for (w, command) in self.workers.iter().zip(commands) {
            match Command::from_py(&command)? {
                Some(command) => {
                    w.commands.send(command).map_err(|_| broken("a worker thread ended"))?;
                    sent.push(true);
                }
                None => sent.push(false),
            }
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
