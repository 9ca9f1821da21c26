//! A LeRobot dataset, written as episodes arrive, in v3.0's layout (`v30`) or v2.1's (`v21`).
//! Both share the frames table, the statistics and how a group of episodes is committed:
//! 1. the group's parquet and MP4 files are finished (v3.0 puts many episodes in a file and
//!    rotates files at the size limits; v2.1 writes files per episode, so an episode is a group);
//! 2. the group's episode metadata, then `info.json`, `stats.json`, the tasks and the card are
//!    written;
//! 3. last, `meta/libero-integral.json` (what has been committed) is replaced atomically.
//!
//! After a crash, `--resume` removes what the uncommitted group wrote. It then runs that group's
//! episodes again: episodes are deterministic, so the dataset comes out the same.

mod v21;
mod v30;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use libero_core::results::lock::{DirLock, LOCK_FILE, LockError};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

pub use crate::card::Card;
pub use crate::layout::{Format, Keys, Layout};
use crate::record::{GRID, KEYPOINTS, Recording};
use crate::stats::Stats;
use crate::table::{Column, Table};
use crate::video::Encoded;

#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("{0}: {1}")]
    Io(String, String),
    #[error(transparent)]
    Table(#[from] crate::table::TableError),
    #[error(transparent)]
    Video(#[from] crate::video::VideoError),
    #[error("{0} already holds a dataset; pass --resume to continue it, or use another --out")]
    Exists(PathBuf),
    #[error("{0} holds a dataset collected with other settings ({1}); use another --out")]
    Mismatch(PathBuf, String),
    #[error(transparent)]
    Locked(#[from] LockError),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> WriteError + '_ {
    move |e| WriteError::Io(path.display().to_string(), e.to_string())
}

/// Who an episode is, so that it can be simulated again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    pub task: String,
    pub instruction: String,
    pub seed: u64,
    pub episode: usize,
    pub init_index: usize,
    pub variant: usize,
    pub success: bool,
}

/// `meta/libero-integral.json`: what has been committed, and the collection it belongs to.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Committed {
    spec: Value,
    layout: Option<Layout>,
    /// Groups committed (the next group's file index).
    groups: usize,
    /// Every (task, seed, episode) collected, kept or left out (`--success-only`).
    cells: BTreeSet<(String, u64, usize)>,
    episodes: usize,
    frames: usize,
    tasks: Vec<String>,
    #[serde(skip)]
    stats: BTreeMap<String, Stats>,
    stats_json: BTreeMap<String, Value>,
}

const STATE_FILE: &str = "meta/libero-integral.json";
/// LeRobot's `chunks_size`: files (v3.0) or episodes (v2.1) per chunk folder.
const CHUNK: usize = 1000;

/// An episode as both layouts write it.
struct Episode<'a> {
    index: usize,
    /// The dataset-wide index of its first frame.
    from: usize,
    length: usize,
    id: &'a Identity,
    /// The data parquet's rows: the numeric features and LeRobot's index columns.
    frames: Table,
    /// agentview, wrist.
    videos: &'a [Encoded],
    /// The episode's statistics per feature: the numeric ones first (`NUMERIC` of them), then
    /// the images and the index columns.
    stats: Vec<(String, Stats)>,
}

/// How many of `Episode::stats` are the numeric features (state, joints, action, 3 tracks).
const NUMERIC: usize = 6;

/// What a layout does with files; `DatasetWriter` keeps the counts and the commit order.
trait Files {
    /// Removes what a group that was never committed left (on `--resume`).
    fn remove_uncommitted(&self, root: &Path, c: &Committed) -> Result<(), WriteError>;
    /// Writes an episode into the open group `group`; true when the group is full.
    fn append(&mut self, root: &Path, layout: &Layout, group: usize, ep: Episode) -> Result<bool, WriteError>;
    /// Finishes the open group's files and writes its episodes' metadata; `c` is what was
    /// committed before it, `new_tasks` the tasks it adds.
    fn finish(&mut self, root: &Path, group: usize, c: &Committed, new_tasks: &[String]) -> Result<(), WriteError>;
    /// Writes the layout's own metadata files (v3.0: the task list; v2.1: GR00T's
    /// `modality.json`, the tasks having been appended to `tasks.jsonl` in `finish`).
    fn write_meta(&self, root: &Path, layout: &Layout, c: &Committed) -> Result<(), WriteError>;
    /// `info.json`'s fields that differ between the layouts.
    fn info(&self, layout: &Layout, c: &Committed) -> serde_json::Map<String, Value>;
}

pub struct DatasetWriter {
    root: PathBuf,
    /// The folder's one writer ([`DirLock`]), held while the writer lives.
    _lock: DirLock,
    layout: Layout,
    /// The dataset card's facts: source, policy, seeds, filter, the protocol fingerprint.
    card: Card,
    committed: Committed,
    files: Box<dyn Files>,
    /// The open group: its episodes and frames, the cells it covers, its statistics and tasks.
    open_episodes: usize,
    open_frames: usize,
    cells: Vec<(String, u64, usize)>,
    stats: BTreeMap<String, Stats>,
    new_tasks: Vec<String>,
}

impl DatasetWriter {
    /// Opens `root` for a collection of `spec` (its identity: suite, policy, seeds, ...):
    /// a new dataset, or with `resume` the one there, its uncommitted files removed.
    pub fn open(root: &Path, layout: Layout, spec: Value, card: Card, resume: bool) -> Result<Self, WriteError> {
        let lock = DirLock::take(root)?;
        let files: Box<dyn Files> = match layout.format {
            Format::V30 => Box::new(v30::Files::default()),
            Format::V21 => Box::new(v21::Files::default()),
        };
        let state_path = root.join(STATE_FILE);
        let committed = if state_path.exists() {
            if !resume {
                return Err(WriteError::Exists(root.to_path_buf()));
            }
            let mut c: Committed =
                serde_json::from_str(&std::fs::read_to_string(&state_path).map_err(io(&state_path))?)
                    .map_err(|e| WriteError::Io(state_path.display().to_string(), e.to_string()))?;
            if c.spec != spec || c.layout.as_ref() != Some(&layout) {
                return Err(WriteError::Mismatch(
                    root.to_path_buf(),
                    format!("recorded {} {:?}, now {} {:?}", c.spec, c.layout, spec, layout),
                ));
            }
            c.stats = c.stats_json.iter().map(|(k, v)| (k.clone(), stats_from_json(v))).collect();
            files.remove_uncommitted(root, &c)?;
            c
        } else {
            let mut entries = std::fs::read_dir(root).map_err(io(root))?;
            if entries.any(|e| e.is_ok_and(|e| e.file_name() != LOCK_FILE)) {
                return Err(WriteError::Exists(root.to_path_buf()));
            }
            Committed { spec, layout: Some(layout.clone()), ..Committed::default() }
        };
        Ok(DatasetWriter {
            root: root.to_path_buf(),
            _lock: lock,
            layout,
            card,
            committed,
            files,
            open_episodes: 0,
            open_frames: 0,
            cells: vec![],
            stats: BTreeMap::new(),
            new_tasks: vec![],
        })
    }

    /// Whether an episode is already in the dataset (or was left out of it).
    pub fn has(&self, task: &str, seed: u64, episode: usize) -> bool {
        self.committed.cells.contains(&(task.to_string(), seed, episode))
    }

    pub fn episodes(&self) -> usize {
        self.committed.episodes + self.open_episodes
    }

    fn task_index(&mut self, instruction: &str) -> usize {
        if let Some(i) = self.committed.tasks.iter().chain(&self.new_tasks).position(|t| t == instruction) {
            return i;
        }
        self.new_tasks.push(instruction.to_string());
        self.committed.tasks.len() + self.new_tasks.len() - 1
    }

    /// Marks an episode collected but left out (an unsuccessful one with `--success-only`).
    pub fn skip(&mut self, id: &Identity) {
        self.cells.push((id.task.clone(), id.seed, id.episode));
    }

    /// Appends an episode to the open group, committing the group when a file is full.
    pub fn append(&mut self, rec: &Recording, id: &Identity) -> Result<(), WriteError> {
        let names = self.layout.keys.names();
        let fps = self.layout.fps as f64;
        let n = rec.frames;
        let index = self.episodes();
        let from = self.committed.frames + self.open_frames;
        let task_index = self.task_index(&id.instruction);
        let widths = [KEYPOINTS * 3, KEYPOINTS * 3, GRID * 3];
        let timestamps: Vec<f32> = (0..n).map(|f| (f as f64 / fps) as f32).collect();
        let mut t = Table::default();
        t.push(names.state, Column::F32s { width: 8, values: rec.state.clone() });
        t.push(names.joints, Column::F32s { width: self.layout.joints, values: rec.joint_state.clone() });
        t.push(names.action, Column::F32s { width: 7, values: rec.action.clone() });
        for k in 0..3 {
            t.push(names.tracks[k], Column::F32s { width: widths[k], values: rec.tracks[k].clone() });
        }
        t.push("timestamp", Column::F32(timestamps.clone()));
        t.push("frame_index", Column::I64((0..n as i64).collect()));
        t.push("episode_index", Column::I64(vec![index as i64; n]));
        t.push("index", Column::I64((from as i64..(from + n) as i64).collect()));
        t.push("task_index", Column::I64(vec![task_index as i64; n]));
        let mut stats = vec![
            (names.state.to_string(), Stats::of(&rec.state, 8)),
            (names.joints.to_string(), Stats::of(&rec.joint_state, self.layout.joints)),
            (names.action.to_string(), Stats::of(&rec.action, 7)),
        ];
        for k in 0..3 {
            stats.push((names.tracks[k].to_string(), Stats::of(&rec.tracks[k], widths[k])));
        }
        for (k, key) in names.images.iter().enumerate() {
            stats.push((key.to_string(), rec.images[k].stats()));
        }
        let column = |values: Vec<f32>| Stats::of(&values, 1);
        stats.extend([
            ("timestamp".to_string(), column(timestamps)),
            ("frame_index".into(), column((0..n).map(|f| f as f32).collect())),
            ("episode_index".into(), column(vec![index as f32; n])),
            ("index".into(), column((from..from + n).map(|f| f as f32).collect())),
            ("task_index".into(), column(vec![task_index as f32; n])),
        ]);
        for (name, s) in &stats {
            let merged = match self.stats.get(name) {
                Some(old) => old.merge(s),
                None => s.clone(),
            };
            self.stats.insert(name.clone(), merged);
        }
        self.cells.push((id.task.clone(), id.seed, id.episode));
        self.open_episodes += 1;
        self.open_frames += n;
        let episode = Episode { index, from, length: n, id, frames: t, videos: &rec.videos, stats };
        if self.files.append(&self.root, &self.layout, self.committed.groups, episode)? {
            self.commit()?;
        }
        Ok(())
    }

    /// Finishes the open group's files and makes its episodes visible.
    pub fn commit(&mut self) -> Result<(), WriteError> {
        if self.open_episodes == 0 && self.cells.is_empty() {
            return Ok(());
        }
        self.files.finish(&self.root, self.committed.groups, &self.committed, &self.new_tasks)?;
        let c = &mut self.committed;
        c.episodes += std::mem::take(&mut self.open_episodes);
        c.frames += std::mem::take(&mut self.open_frames);
        c.tasks.append(&mut self.new_tasks);
        c.cells.extend(self.cells.drain(..));
        for (name, s) in std::mem::take(&mut self.stats) {
            let merged = match c.stats.get(&name) {
                Some(old) => old.merge(&s),
                None => s,
            };
            c.stats.insert(name, merged);
        }
        c.stats_json = c
            .stats
            .iter()
            .map(|(k, s)| {
                let mut v = s.to_json(self.layout.keys.names().images.contains(&k.as_str()));
                // Per component, so that a component never seen (all NaN) stays out when resumed.
                v["counts"] = json!(s.count);
                (k.clone(), v)
            })
            .collect();
        c.groups += 1;
        self.write_meta()?;
        let state = self.root.join(STATE_FILE);
        let tmp = state.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(&self.committed).expect("serializes")).map_err(io(&tmp))?;
        std::fs::rename(&tmp, &state).map_err(io(&state))
    }

    fn write_meta(&self) -> Result<(), WriteError> {
        let meta = self.root.join("meta");
        std::fs::create_dir_all(&meta).map_err(io(&meta))?;
        let c = &self.committed;
        self.files.write_meta(&self.root, &self.layout, c)?;
        let stats: serde_json::Map<String, Value> = c
            .stats_json
            .iter()
            .map(|(k, v)| {
                let mut v = v.clone();
                v.as_object_mut().expect("an object").remove("counts");
                (k.clone(), v)
            })
            .collect();
        std::fs::write(meta.join("stats.json"), serde_json::to_string_pretty(&stats).expect("serializes"))
            .map_err(io(&meta))?;
        std::fs::write(meta.join("info.json"), serde_json::to_string_pretty(&self.info()).expect("serializes"))
            .map_err(io(&meta))?;
        std::fs::write(
            self.root.join("README.md"),
            self.card.markdown(&self.layout, c.episodes, c.frames, c.tasks.len()),
        )
        .map_err(io(&self.root))?;
        Ok(())
    }

    /// `meta/info.json`, with the fields of the layout's LeRobot version.
    fn info(&self) -> Value {
        let l = &self.layout;
        let c = &self.committed;
        let mut info = self.files.info(l, c);
        for (key, value) in [
            ("robot_type", json!(l.robot_type)),
            ("total_episodes", json!(c.episodes)),
            ("total_frames", json!(c.frames)),
            ("total_tasks", json!(c.tasks.len())),
            ("chunks_size", json!(CHUNK)),
            ("fps", json!(l.fps)),
            ("splits", json!({"train": format!("0:{}", c.episodes)})),
            ("features", Value::Object(l.features())),
        ] {
            info.insert(key.into(), value);
        }
        info.insert(
            "libero_integral".into(),
            json!({
                "frames": "one per 20 Hz control step: the observation a policy gets, then the action applied to it; fps is a label and never subsamples",
                "images": "upright and mirrored left to right (MuJoCo's render turned by 180 degrees), as openpi's LIBERO converter stores them",
                "tracks": "per point [u, v, visible] in pixels of the stored images (u from their left, v down); u and v are NaN where a point has no pixel, and stats skip them; the wrist grid is anchored anew every 16 steps",
                "joint_state": "arm joint positions, NaN-padded to the widest arm collected",
                "episode_identity": format!("{} libero/task, libero/seed, libero/episode, libero/init_index, libero/variant, libero/success", l.format.episodes_meta()),
            }),
        );
        Value::Object(info)
    }
}

fn stats_from_json(v: &Value) -> Stats {
    let flat = |k: &str| -> Vec<f64> {
        v[k].as_array()
            .map(|a| a.iter().map(|x| x.as_f64().or_else(|| x[0][0].as_f64()).unwrap_or(f64::NAN)).collect())
            .unwrap_or_default()
    };
    let count = v["counts"].as_array().map(|a| a.iter().map(|x| x.as_u64().unwrap_or(0)).collect()).unwrap_or_default();
    Stats {
        min: flat("min"),
        max: flat("max"),
        mean: flat("mean"),
        std: flat("std"),
        count,
        quantiles: crate::stats::QUANTILES.iter().map(|(_, name)| flat(name)).collect(),
    }
}

/// Every file under `dir`, at any depth, in name order (none if it does not exist).
pub(crate) fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut dirs = vec![dir.to_path_buf()];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() { dirs.push(p) } else { out.push(p) }
        }
    }
    out.sort();
    out
}
