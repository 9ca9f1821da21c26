//! The run directory, read and written here only: `run.json` (what identifies the run, so
//! `--resume` continues the same one) and `episodes.jsonl` (one line per finished episode,
//! appended and flushed before the next is reported, so an interrupted run loses nothing).

use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::fingerprint::Fingerprint;
use super::grid::Grid;
use super::lock::{DirLock, LockError};
use super::records::{EpisodeResult, RunSpec};

pub const EPISODES_FILE: &str = "episodes.jsonl";
pub const RUN_FILE: &str = "run.json";
/// Where a torn last line of `episodes.jsonl` (a crash or a full disk mid-write) is kept.
pub const TORN_FILE: &str = "episodes.jsonl.torn";

#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error("{path}: {detail}")]
    Io { path: PathBuf, detail: String },
    #[error("{0} already holds results of another run ({1}); use another --out")]
    Mismatch(PathBuf, String),
    #[error("{0} holds a run on another simulator, data or protocol ({1}); use another --out")]
    Drift(PathBuf, String),
    #[error("{0} holds no run (no {RUN_FILE}); give the --out folder of an eval")]
    NotARun(PathBuf),
    #[error(
        "{path}: not a run file ({detail}); it is written whole, so something else changed it: restore it or use another --out"
    )]
    CorruptRun { path: PathBuf, detail: String },
    #[error("{0} already holds results; pass --resume to continue that run, or use another --out")]
    Exists(PathBuf),
    #[error("{path}:{line}: not an episode record: {detail}")]
    Corrupt { path: PathBuf, line: usize, detail: String },
    #[error("{path}:{line}: {detail}, which is not in this run's grid (run.json)")]
    OutOfGrid { path: PathBuf, line: usize, detail: String },
    #[error(
        "{path}: lines {first} and {second} record different outcomes of {task}, seed {seed}, episode {episode}; remove the wrong one"
    )]
    Conflict { path: PathBuf, first: usize, second: usize, task: String, seed: u64, episode: usize },
    #[error(transparent)]
    Locked(#[from] LockError),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunDirError + '_ {
    move |e| RunDirError::Io { path: path.to_path_buf(), detail: e.to_string() }
}

/// `run.json`: the run's identity and, for runs since the cluster issue, its fingerprint.
#[derive(Serialize, Deserialize)]
struct RunFile {
    #[serde(flatten)]
    spec: RunSpec,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    fingerprint: Option<Fingerprint>,
}

/// What [`RunDir::prepare`] found.
#[derive(Debug, Default)]
pub struct Prepared {
    /// The episodes recorded so far (with `resume`).
    pub existing: Vec<EpisodeResult>,
    /// Whether a torn last line was moved aside.
    pub torn: bool,
    /// Fields of the fingerprint that differ only in the project's version or revision.
    pub warnings: Vec<String>,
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
        Ok(self.run_file()?.spec)
    }

    /// The run's fingerprint; `None` for runs recorded before fingerprints were.
    pub fn fingerprint(&self) -> Result<Option<Fingerprint>, RunDirError> {
        Ok(self.run_file()?.fingerprint)
    }

    fn run_file(&self) -> Result<RunFile, RunDirError> {
        let path = self.dir.join(RUN_FILE);
        let text = match fs::read_to_string(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(RunDirError::NotARun(self.dir.clone())),
            r => r.map_err(io(&path))?,
        };
        serde_json::from_str(&text).map_err(|e| RunDirError::CorruptRun { path, detail: e.to_string() })
    }

    /// Writes `run.json` (used by `merge` for the merged run).
    pub fn write_spec(&self, spec: &RunSpec, fingerprint: Option<&Fingerprint>) -> Result<(), RunDirError> {
        fs::create_dir_all(&self.dir).map_err(io(&self.dir))?;
        let path = self.dir.join(RUN_FILE);
        let text = serde_json::to_string_pretty(&RunFile { spec: spec.clone(), fingerprint: fingerprint.cloned() })
            .expect("run file serializes");
        replace_file(&path, text.as_bytes()).map_err(io(&path))
    }

    /// Replaces `episodes.jsonl` with these records, written to a temporary file first.
    pub fn write_episodes(&self, records: &[EpisodeResult]) -> Result<(), RunDirError> {
        let path = self.dir.join(EPISODES_FILE);
        let mut text = Vec::new();
        for r in records {
            text.extend(serde_json::to_vec(r).expect("episode results serialize"));
            text.push(b'\n');
        }
        replace_file(&path, &text).map_err(io(&path))
    }

    /// The records of `episodes.jsonl` with their line numbers, and whether its last line is
    /// torn (no newline: a crash or a full disk mid-write), which is left out.
    fn lines(&self) -> Result<(Vec<(usize, EpisodeResult)>, bool), RunDirError> {
        let path = self.dir.join(EPISODES_FILE);
        let text = match fs::read(&path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((vec![], false)),
            Err(e) => return Err(io(&path)(e)),
        };
        let torn = !text.is_empty() && !text.ends_with(b"\n");
        let complete = &text[..text.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1)];
        let mut out = Vec::new();
        for (i, line) in complete.split(|b| *b == b'\n').enumerate() {
            if line.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            let record = serde_json::from_slice(line).map_err(|e| RunDirError::Corrupt {
                path: path.clone(),
                line: i + 1,
                detail: e.to_string(),
            })?;
            out.push((i + 1, record));
        }
        Ok((out, torn))
    }

    /// Every record, as written (duplicates included); a torn last line is left out.
    pub fn episodes(&self) -> Result<Vec<EpisodeResult>, RunDirError> {
        Ok(self.lines()?.0.into_iter().map(|(_, r)| r).collect())
    }

    /// One record per episode of `spec`'s grid, in first-recorded order: a later record
    /// supersedes an earlier one of an episode that was not run; finished records that agree
    /// count once, ones that disagree are an error naming both lines, as is a record outside
    /// the grid.
    pub fn records(&self, spec: &RunSpec) -> Result<Vec<EpisodeResult>, RunDirError> {
        let path = self.dir.join(EPISODES_FILE);
        let grid = Grid::new(spec);
        let mut index: std::collections::HashMap<(String, u64, usize), usize> = std::collections::HashMap::new();
        let mut kept: Vec<(usize, EpisodeResult)> = Vec::new();
        for (line, r) in self.lines()?.0 {
            let outside = if !spec.tasks.iter().any(|t| t.id == r.task) {
                Some(format!("task {}", r.task))
            } else if !spec.seeds.contains(&r.seed) {
                Some(format!("seed {}", r.seed))
            } else if r.episode >= spec.episodes_per_task {
                Some(format!("episode {}", r.episode))
            } else if !grid.holds(&r.task, r.seed, r.episode) {
                Some(format!("{}, seed {}, episode {} (another shard's)", r.task, r.seed, r.episode))
            } else {
                None
            };
            if let Some(detail) = outside {
                return Err(RunDirError::OutOfGrid { path, line, detail });
            }
            let key = (r.task.clone(), r.seed, r.episode);
            match index.get(&key) {
                None => {
                    index.insert(key, kept.len());
                    kept.push((line, r));
                }
                Some(&k) => {
                    let (first, old) = &kept[k];
                    if !old.finished() {
                        kept[k] = (line, r);
                    } else if r.finished() && !old.agrees(&r) {
                        return Err(RunDirError::Conflict {
                            path,
                            first: *first,
                            second: line,
                            task: r.task,
                            seed: r.seed,
                            episode: r.episode,
                        });
                    }
                }
            }
        }
        Ok(kept.into_iter().map(|(_, r)| r).collect())
    }

    /// Checks the directory against `spec` and `fingerprint`, writes `run.json`, moves a torn
    /// last line of `episodes.jsonl` aside (to [`TORN_FILE`], so nothing is ever appended to a
    /// fragment) and returns the episodes recorded so far (only with `resume`; results of any
    /// other run, or of the same run on another simulator, data or protocol, are refused). The
    /// fingerprint is asked for only once the folder is known to be this run's to write (it may
    /// take a while: `eval` checks its tasks' premises), so a wrong `--out` is refused at once.
    pub fn prepare(
        &self,
        spec: &RunSpec,
        fingerprint: impl FnOnce() -> Option<Fingerprint>,
        resume: bool,
    ) -> Result<Prepared, RunDirError> {
        fs::create_dir_all(&self.dir).map_err(io(&self.dir))?;
        let run_path = self.dir.join(RUN_FILE);
        let (lines, torn) = self.lines()?;
        let old = if run_path.exists() { Some(self.run_file()?) } else { None };
        if let Some(old) = &old
            && &old.spec != spec
        {
            return Err(RunDirError::Mismatch(self.dir.clone(), differences(&old.spec, spec)));
        }
        if (!lines.is_empty() || torn) && (old.is_none() || !resume) {
            return Err(RunDirError::Exists(self.dir.clone()));
        }
        let fingerprint = fingerprint();
        let mut warnings = Vec::new();
        if let (Some(a), Some(b)) = (old.and_then(|o| o.fingerprint), &fingerprint) {
            let d = a.differences(b);
            if !d.results.is_empty() {
                return Err(RunDirError::Drift(self.dir.clone(), d.results.join("; ")));
            }
            warnings = d.project;
        }
        if torn {
            self.set_torn_aside()?;
        }
        let existing = self.records(spec)?;
        self.write_spec(spec, fingerprint.as_ref())?;
        Ok(Prepared { existing, torn, warnings })
    }

    fn set_torn_aside(&self) -> Result<(), RunDirError> {
        let path = self.dir.join(EPISODES_FILE);
        let bytes = fs::read(&path).map_err(io(&path))?;
        let cut = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
        let torn_path = self.dir.join(TORN_FILE);
        let mut torn = OpenOptions::new().create(true).append(true).open(&torn_path).map_err(io(&torn_path))?;
        torn.write_all(&bytes[cut..])
            .and_then(|_| torn.write_all(b"\n"))
            .and_then(|_| torn.sync_data())
            .map_err(io(&torn_path))?;
        let file = OpenOptions::new().write(true).open(&path).map_err(io(&path))?;
        file.set_len(cut as u64).and_then(|_| file.sync_data()).map_err(io(&path))
    }

    /// Takes the directory for one writer ([`DirLock`]): a second `eval` or `merge` on it is
    /// refused while the guard lives.
    pub fn lock(&self) -> Result<DirLock, RunDirError> {
        Ok(DirLock::take(&self.dir)?)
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
    /// Writes the record as one line with a single `write` and syncs it to disk before
    /// returning, so a finished episode is on disk before the next is reported. A failed write
    /// (a full disk) leaves at most a torn last line, which the next `prepare` moves aside.
    pub fn append(&mut self, result: &EpisodeResult) -> Result<(), RunDirError> {
        let mut line = serde_json::to_vec(result).expect("episode results serialize");
        line.push(b'\n');
        self.file.write_all(&line).and_then(|_| self.file.sync_data()).map_err(io(&self.path))
    }
}

/// Replaces `path` with `bytes` whole or not at all: written and synced under a temporary name,
/// then renamed over it, so a crash or a full disk leaves the old file, never a cut one.
pub fn replace_file(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    let tmp = path.with_file_name(name);
    let written = File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_data()
    });
    match written.and_then(|_| fs::rename(&tmp, path)) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// What differs between two run specs, field by field.
pub(crate) fn differences(old: &RunSpec, new: &RunSpec) -> String {
    let mut d = Vec::new();
    let mut field = |name: &str, a: String, b: String| {
        if a != b {
            d.push(format!("{name} {a} there, {b} now"));
        }
    };
    field("policy", old.policy.clone(), new.policy.clone());
    field("suite", old.suite.clone(), new.suite.clone());
    field("seeds", format!("{:?}", old.seeds), format!("{:?}", new.seeds));
    field("episodes", old.episodes_per_task.to_string(), new.episodes_per_task.to_string());
    field("wait", old.wait_steps.to_string(), new.wait_steps.to_string());
    field("replan", old.replan.to_string(), new.replan.to_string());
    field("protocol", old.protocol.clone(), new.protocol.clone());
    field("robot init", format!("{:?}", old.robot_init), format!("{:?}", new.robot_init));
    let shard = |s: &RunSpec| s.shard.map_or("none".to_string(), |s| s.to_string());
    field("shard", shard(old), shard(new));
    let ids = |s: &RunSpec| s.tasks.iter().map(|t| t.id.as_str()).collect::<Vec<_>>().join(",");
    if ids(old) != ids(new) {
        d.push(format!("tasks {} there, {} now", old.tasks.len(), new.tasks.len()));
    } else if old.tasks != new.tasks {
        d.push("task settings (embodiment or step cap) differ".into());
    }
    d.join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::{EpisodeError, ErrorKind};
    use crate::results::records::TaskEntry;
    use crate::task::variation::RobotInitMode;

    fn spec() -> RunSpec {
        let task = TaskEntry {
            id: "t".into(),
            category: None,
            embodiment: "panda".into(),
            max_steps: 10,
            base_suite: None,
            dimension: None,
            level: None,
        };
        RunSpec {
            policy: "zero".into(),
            suite: "s".into(),
            tasks: vec![task],
            seeds: vec![0],
            episodes_per_task: 2,
            wait_steps: 10,
            replan: 5,
            protocol: "openpi".into(),
            robot_init: RobotInitMode::Perturbed,
            shard: None,
        }
    }

    fn dir(name: &str) -> RunDir {
        let d = std::env::temp_dir().join(format!("run-dir-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        RunDir::new(&d)
    }

    fn done(episode: usize, success: bool) -> EpisodeResult {
        EpisodeResult {
            success,
            steps: 7,
            error: None,
            error_kind: None,
            ..EpisodeResult::failed("t", 0, episode, 0, EpisodeError::new(ErrorKind::Internal, ""))
        }
    }

    fn append_raw(run: &RunDir, bytes: &[u8]) {
        OpenOptions::new().append(true).open(run.dir.join(EPISODES_FILE)).unwrap().write_all(bytes).unwrap();
    }

    #[test]
    fn a_torn_last_line_is_moved_aside_and_never_appended_to() {
        let run = dir("torn");
        assert!(run.prepare(&spec(), || None, false).unwrap().existing.is_empty());
        let r = EpisodeResult::failed("t", 0, 0, 3, EpisodeError::new(ErrorKind::Connection, "down"));
        run.appender().unwrap().append(&r).unwrap();
        append_raw(&run, b"{\"task\": \"t\", \"se");
        // Readers leave the torn line out; the kind is in the record.
        assert_eq!(run.episodes().unwrap(), vec![r.clone()]);
        assert!(serde_json::to_string(&r).unwrap().contains("\"error_kind\":\"connection\""));
        assert!(matches!(run.prepare(&spec(), || None, false), Err(RunDirError::Exists(_))));
        assert!(matches!(RunDir::new(&run.dir.join("nothing")).spec(), Err(RunDirError::NotARun(_))));
        let err = run.prepare(&RunSpec { seeds: vec![1], ..spec() }, || None, true).err().unwrap().to_string();
        assert!(err.contains("seeds [0] there, [1] now"), "{err}");
        // Resuming moves the fragment aside, so the next record starts on a line of its own.
        let Prepared { existing, torn, .. } = run.prepare(&spec(), || None, true).unwrap();
        assert!(torn && existing == vec![r]);
        assert_eq!(fs::read_to_string(run.dir.join(TORN_FILE)).unwrap(), "{\"task\": \"t\", \"se\n");
        run.appender().unwrap().append(&done(1, true)).unwrap();
        assert_eq!(run.episodes().unwrap().len(), 2);
        fs::remove_dir_all(&run.dir).unwrap();
    }

    #[test]
    fn later_records_supersede_not_run_ones_and_conflicts_are_refused() {
        let run = dir("dups");
        run.prepare(&spec(), || None, false).unwrap();
        let mut a = run.appender().unwrap();
        a.append(&EpisodeResult::failed("t", 0, 0, 0, EpisodeError::new(ErrorKind::Timeout, "slow"))).unwrap();
        a.append(&done(0, true)).unwrap();
        a.append(&done(1, false)).unwrap();
        a.append(&done(1, false)).unwrap();
        let records = run.records(&spec()).unwrap();
        assert_eq!(
            records.iter().map(|r| (r.episode, r.success, r.finished())).collect::<Vec<_>>(),
            [(0, true, true), (1, false, true)]
        );
        a.append(&done(1, true)).unwrap();
        let err = run.records(&spec()).unwrap_err().to_string();
        assert!(err.contains("lines 3 and 5 record different outcomes of t, seed 0, episode 1"), "{err}");
        a.append(&EpisodeResult { seed: 9, ..done(0, true) }).unwrap();
        fs::write(
            run.dir.join(EPISODES_FILE),
            serde_json::to_string(&EpisodeResult { seed: 9, ..done(0, true) }).unwrap() + "\n",
        )
        .unwrap();
        let err = run.records(&spec()).unwrap_err().to_string();
        assert!(err.contains(":1: seed 9, which is not in this run's grid"), "{err}");
        fs::remove_dir_all(&run.dir).unwrap();
    }

    #[test]
    fn a_full_disk_is_an_error_that_loses_nothing_written_before() {
        let run = dir("full");
        run.prepare(&spec(), || None, false).unwrap();
        run.appender().unwrap().append(&done(0, true)).unwrap();
        // /dev/full fails every write with ENOSPC, as a full disk does.
        let mut full = Appender {
            path: PathBuf::from("/dev/full"),
            file: OpenOptions::new().append(true).open("/dev/full").unwrap(),
        };
        let err = full.append(&done(1, true)).unwrap_err().to_string();
        assert!(err.starts_with("/dev/full: ") && err.contains("No space left"), "{err}");
        let Prepared { existing, torn, .. } = run.prepare(&spec(), || None, true).unwrap();
        assert_eq!((existing, torn), (vec![done(0, true)], false));
        fs::remove_dir_all(&run.dir).unwrap();
    }

    #[test]
    fn a_replaced_file_is_whole_or_left_as_it_was() {
        let run = dir("replace");
        fs::create_dir_all(&run.dir).unwrap();
        let report = run.dir.join("report.md");
        replace_file(&report, b"first").unwrap();
        replace_file(&report, b"second").unwrap();
        assert_eq!(fs::read(&report).unwrap(), b"second");
        // The temporary file cannot be written (as on a full disk): the old report stays.
        fs::create_dir_all(run.dir.join("report.md.tmp/blocked")).unwrap();
        assert!(replace_file(&report, b"third").is_err());
        assert_eq!(fs::read(&report).unwrap(), b"second");
        fs::remove_dir_all(&run.dir).unwrap();
    }
}
