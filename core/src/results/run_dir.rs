//! The run directory, read and written here only: `run.json` (what identifies the run, so
//! `--resume` continues the same one) and `episodes.jsonl` (one line per finished episode,
//! appended and flushed before the next is reported, so an interrupted run loses nothing).

use std::fs::{self, File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use libero_interface::Decision;
use serde::{Deserialize, Serialize};

use crate::error::{EpisodeError, ErrorKind};

pub const EPISODES_FILE: &str = "episodes.jsonl";
pub const RUN_FILE: &str = "run.json";

#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error("{path}: {detail}")]
    Io { path: PathBuf, detail: String },
    #[error("{0} already holds results of another run ({1}); use another --out")]
    Mismatch(PathBuf, String),
    #[error("{0} already holds results; pass --resume to continue that run, or use another --out")]
    Exists(PathBuf),
    #[error("{path}:{line}: not an episode record: {detail}")]
    Corrupt { path: PathBuf, line: usize, detail: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunDirError + '_ {
    move |e| RunDirError::Io { path: path.to_path_buf(), detail: e.to_string() }
}

/// What identifies a run; stored in `run.json` so `--resume` continues the same run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    pub policy: String,
    pub suite: String,
    pub tasks: Vec<TaskEntry>,
    pub seeds: Vec<u64>,
    pub episodes_per_task: usize,
    pub wait_steps: u32,
    pub replan: usize,
}

/// A task of a run, with what the report needs to know about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskEntry {
    pub id: String,
    pub category: Option<String>,
    pub embodiment: String,
    pub max_steps: u32,
}

/// One finished episode, as a line of `episodes.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub task: String,
    pub seed: u64,
    pub episode: usize,
    pub init_index: usize,
    pub success: bool,
    /// Policy steps taken (wait steps excluded).
    pub steps: u32,
    pub seconds: f64,
    pub error: Option<String>,
    /// What kind of error `error` is (see [`ErrorKind`]); absent when there was none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_kind: Option<ErrorKind>,
    /// For policies that predict tracks: mean pixel error against the executed motion's
    /// ground truth, and TAP-Vid's δ_avg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track_error: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track_delta_avg: Option<f64>,
    /// A selection policy's decisions: every candidate's score and the one executed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub decisions: Vec<Decision>,
}

impl EpisodeResult {
    /// An episode that ended before it ran (or with nothing but an error).
    pub fn failed(task: &str, seed: u64, episode: usize, init_index: usize, error: EpisodeError) -> Self {
        EpisodeResult {
            task: task.to_string(),
            seed,
            episode,
            init_index,
            success: false,
            steps: 0,
            seconds: 0.0,
            error: Some(error.message),
            error_kind: Some(error.kind),
            track_error: None,
            track_delta_avg: None,
            decisions: vec![],
        }
    }
}

/// A run directory.
pub struct RunDir {
    pub dir: PathBuf,
}

impl RunDir {
    pub fn new(dir: &Path) -> Self {
        RunDir { dir: dir.to_path_buf() }
    }

    pub fn spec(&self) -> Result<RunSpec, RunDirError> {
        let path = self.dir.join(RUN_FILE);
        let text = fs::read_to_string(&path).map_err(io(&path))?;
        serde_json::from_str(&text).map_err(|e| RunDirError::Io { path, detail: e.to_string() })
    }

    /// Every finished episode recorded; a torn last line (a crash mid-write) is ignored.
    pub fn episodes(&self) -> Result<Vec<EpisodeResult>, RunDirError> {
        let path = self.dir.join(EPISODES_FILE);
        let file = match File::open(&path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
            Err(e) => return Err(io(&path)(e)),
        };
        let lines: Vec<String> = BufReader::new(file).lines().collect::<Result<_, _>>().map_err(io(&path))?;
        let mut out = Vec::new();
        for (i, line) in lines.iter().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            match serde_json::from_str(line) {
                Ok(r) => out.push(r),
                Err(_) if i + 1 == lines.len() => {}
                Err(e) => return Err(RunDirError::Corrupt { path: path.clone(), line: i + 1, detail: e.to_string() }),
            }
        }
        Ok(out)
    }

    /// Checks the directory against `spec`, writes `run.json`, and returns the episodes already
    /// done (only with `resume`; results of any other run are refused).
    pub fn prepare(&self, spec: &RunSpec, resume: bool) -> Result<Vec<EpisodeResult>, RunDirError> {
        fs::create_dir_all(&self.dir).map_err(io(&self.dir))?;
        let run_path = self.dir.join(RUN_FILE);
        let existing = self.episodes()?;
        if run_path.exists() {
            let old = self.spec()?;
            if &old != spec {
                return Err(RunDirError::Mismatch(self.dir.clone(), format!("policy {}, suite {}, seeds {:?}, {} episodes", old.policy, old.suite, old.seeds, old.episodes_per_task)));
            }
            if !existing.is_empty() && !resume {
                return Err(RunDirError::Exists(self.dir.clone()));
            }
        } else if !existing.is_empty() {
            return Err(RunDirError::Exists(self.dir.clone()));
        }
        let text = serde_json::to_string_pretty(spec).expect("run spec serializes");
        fs::write(&run_path, text).map_err(io(&run_path))?;
        Ok(existing)
    }

    /// Opens `episodes.jsonl` for appending records.
    pub fn appender(&self) -> Result<Appender, RunDirError> {
        let path = self.dir.join(EPISODES_FILE);
        let file = OpenOptions::new().create(true).append(true).open(&path).map_err(io(&path))?;
        Ok(Appender { path, file })
    }

    /// A subfolder (`videos`, `episodes`), created.
    pub fn subdir(&self, name: &str) -> Result<PathBuf, RunDirError> {
        let d = self.dir.join(name);
        fs::create_dir_all(&d).map_err(io(&d))?;
        Ok(d)
    }
}

/// Appends episode records to `episodes.jsonl`, each flushed before `append` returns.
pub struct Appender {
    path: PathBuf,
    file: File,
}

impl Appender {
    pub fn append(&mut self, result: &EpisodeResult) -> Result<(), RunDirError> {
        let line = serde_json::to_string(result).expect("episode results serialize");
        writeln!(self.file, "{line}").and_then(|_| self.file.flush()).map_err(io(&self.path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> RunSpec {
        RunSpec { policy: "zero".into(), suite: "s".into(), tasks: vec![], seeds: vec![0], episodes_per_task: 1, wait_steps: 10, replan: 5 }
    }

    #[test]
    fn records_round_trip_and_a_torn_last_line_is_ignored() {
        let dir = std::env::temp_dir().join(format!("run-dir-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let run = RunDir::new(&dir);
        assert!(run.prepare(&spec(), false).unwrap().is_empty());
        let r = EpisodeResult::failed("t", 0, 0, 3, EpisodeError::new(ErrorKind::Connection, "down"));
        run.appender().unwrap().append(&r).unwrap();
        fs::OpenOptions::new().append(true).open(dir.join(EPISODES_FILE)).unwrap().write_all(b"{\"task\": \"t\", \"se").unwrap();
        let back = run.episodes().unwrap();
        assert_eq!(back, vec![r]);
        assert!(serde_json::to_string(&back[0]).unwrap().contains("\"error_kind\":\"connection\""));
        assert!(matches!(run.prepare(&spec(), false), Err(RunDirError::Exists(_))));
        assert!(matches!(run.prepare(&RunSpec { seeds: vec![1], ..spec() }, true), Err(RunDirError::Mismatch(..))));
        assert_eq!(run.prepare(&spec(), true).unwrap().len(), 1);
        fs::remove_dir_all(dir).unwrap();
    }
}
