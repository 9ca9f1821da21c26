//! The LeRobot v3.0 layout, written as episodes arrive:
//!
//! ```text
//! data/chunk-000/file-000.parquet        many episodes' frames
//! videos/KEY/chunk-000/file-000.mp4      many episodes' frames of one camera
//! meta/info.json  meta/stats.json  meta/tasks.parquet  meta/episodes/chunk-000/file-000.parquet
//! ```
//!
//! Files rotate together, as a group, when the data file passes its size limit or a video file
//! passes its own (LeRobot's 100 and 200 MB by default). A group becomes visible only when it is
//! committed:
//! 1. its parquet and MP4 files are finished;
//! 2. its episodes' metadata file and `info.json`, `stats.json`, `tasks.parquet` and the card are
//!    written;
//! 3. last, `meta/libero-integral.json` (what has been committed) is replaced atomically.
//!
//! After a crash, `--resume` deletes the files of the group that was not committed. It then runs
//! that group's episodes again: episodes are deterministic, so the dataset comes out the same.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

pub use crate::card::Card;
pub use crate::layout::{Keys, Layout};
use crate::record::{GRID, KEYPOINTS, Recording};
use crate::stats::Stats;
use crate::table::{Column, ParquetFile, Table, pandas_index, write};
use crate::video::VideoFile;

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
const CHUNK: usize = 1000;

fn chunk_file(group: usize) -> String {
    format!("chunk-{:03}/file-{:03}", group / CHUNK, group % CHUNK)
}

pub struct DatasetWriter {
    root: PathBuf,
    layout: Layout,
    /// The dataset card's facts: source, policy, seeds, filter, the protocol fingerprint.
    card: Card,
    committed: Committed,
    data: Option<ParquetFile>,
    videos: Vec<Option<(VideoFile, u64)>>,
    /// The open group's episodes: metadata rows, cells, stats.
    rows: Vec<Table>,
    cells: Vec<(String, u64, usize)>,
    stats: BTreeMap<String, Stats>,
    new_tasks: Vec<String>,
}

impl DatasetWriter {
    /// Opens `root` for a collection of `spec` (its identity: suite, policy, seeds, ...):
    /// a new dataset, or with `resume` the one there, its uncommitted files removed.
    pub fn open(root: &Path, layout: Layout, spec: Value, card: Card, resume: bool) -> Result<Self, WriteError> {
        let state_path = root.join(STATE_FILE);
        let committed = if state_path.exists() {
            if !resume {
                return Err(WriteError::Exists(root.to_path_buf()));
            }
            let mut c: Committed = serde_json::from_str(&std::fs::read_to_string(&state_path).map_err(io(&state_path))?).map_err(|e| WriteError::Io(state_path.display().to_string(), e.to_string()))?;
            if c.spec != spec || c.layout.as_ref() != Some(&layout) {
                return Err(WriteError::Mismatch(root.to_path_buf(), format!("recorded {} {:?}, now {} {:?}", c.spec, c.layout, spec, layout)));
            }
            c.stats = c.stats_json.iter().map(|(k, v)| (k.clone(), stats_from_json(v))).collect();
            remove_uncommitted(root, c.groups)?;
            c
        } else {
            if root.exists() && std::fs::read_dir(root).map_err(io(root))?.next().is_some() {
                return Err(WriteError::Exists(root.to_path_buf()));
            }
            Committed { spec, layout: Some(layout.clone()), ..Committed::default() }
        };
        Ok(DatasetWriter { root: root.to_path_buf(), layout, card, committed, data: None, videos: vec![None, None], rows: vec![], cells: vec![], stats: BTreeMap::new(), new_tasks: vec![] })
    }

    /// Whether an episode is already in the dataset (or was left out of it).
    pub fn has(&self, task: &str, seed: u64, episode: usize) -> bool {
        self.committed.cells.contains(&(task.to_string(), seed, episode))
    }

    pub fn episodes(&self) -> usize {
        self.committed.episodes + self.rows.len()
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
        let episode_index = self.episodes();
        let from = self.committed.frames + self.rows.iter().map(|r| length_of(r)).sum::<usize>();
        let task_index = self.task_index(&id.instruction);
        let group = self.committed.groups;
        let mut t = Table::default();
        t.push(names.state, Column::F32s { width: 8, values: rec.state.clone() });
        t.push(names.joints, Column::F32s { width: self.layout.joints, values: rec.joint_state.clone() });
        t.push(names.action, Column::F32s { width: 7, values: rec.action.clone() });
        let widths = [KEYPOINTS * 3, KEYPOINTS * 3, GRID * 3];
        for k in 0..3 {
            t.push(names.tracks[k], Column::F32s { width: widths[k], values: rec.tracks[k].clone() });
        }
        t.push("timestamp", Column::F32((0..n).map(|f| (f as f64 / fps) as f32).collect()));
        t.push("frame_index", Column::I64((0..n as i64).collect()));
        t.push("episode_index", Column::I64(vec![episode_index as i64; n]));
        t.push("index", Column::I64((from as i64..(from + n) as i64).collect()));
        t.push("task_index", Column::I64(vec![task_index as i64; n]));
        if self.data.is_none() {
            let path = self.root.join(format!("data/{}.parquet", chunk_file(group)));
            std::fs::create_dir_all(path.parent().expect("in a chunk")).map_err(io(&path))?;
            self.data = Some(ParquetFile::create(&path, &t, HashMap::new())?);
        }
        self.data.as_mut().expect("just opened").append(&t)?;
        // The episode's row of meta/episodes.
        let mut row = Table::default();
        row.push("episode_index", Column::I64(vec![episode_index as i64]));
        row.push("tasks", Column::StrLists(vec![vec![id.instruction.clone()]]));
        row.push("length", Column::I64(vec![n as i64]));
        row.push("data/chunk_index", Column::I64(vec![(group / CHUNK) as i64]));
        row.push("data/file_index", Column::I64(vec![(group % CHUNK) as i64]));
        row.push("dataset_from_index", Column::I64(vec![from as i64]));
        row.push("dataset_to_index", Column::I64(vec![(from + n) as i64]));
        for (k, key) in names.images.iter().enumerate() {
            let e = &rec.videos[k];
            if self.videos[k].is_none() {
                let path = self.root.join(format!("videos/{key}/{}.mp4", chunk_file(group)));
                std::fs::create_dir_all(path.parent().expect("in a chunk")).map_err(io(&path))?;
                self.videos[k] = Some((VideoFile::create(&path, e, self.layout.fps)?, 0));
            }
            let (file, bytes) = self.videos[k].as_mut().expect("just opened");
            let start = file.append(e)?;
            *bytes += e.frames.iter().map(|(b, _)| b.len() as u64).sum::<u64>();
            row.push(&format!("videos/{key}/chunk_index"), Column::I64(vec![(group / CHUNK) as i64]));
            row.push(&format!("videos/{key}/file_index"), Column::I64(vec![(group % CHUNK) as i64]));
            row.push(&format!("videos/{key}/from_timestamp"), Column::F32(vec![(start as f64 / fps) as f32]));
            row.push(&format!("videos/{key}/to_timestamp"), Column::F32(vec![((start + n as u64) as f64 / fps) as f32]));
        }
        row.push("meta/episodes/chunk_index", Column::I64(vec![(group / CHUNK) as i64]));
        row.push("meta/episodes/file_index", Column::I64(vec![(group % CHUNK) as i64]));
        // Per-episode statistics of the numeric features.
        let mut episode_stats = vec![
            (names.state.to_string(), Stats::of(&rec.state, 8)),
            (names.joints.to_string(), Stats::of(&rec.joint_state, self.layout.joints)),
            (names.action.to_string(), Stats::of(&rec.action, 7)),
        ];
        for k in 0..3 {
            episode_stats.push((names.tracks[k].to_string(), Stats::of(&rec.tracks[k], widths[k])));
        }
        for (name, s) in &episode_stats {
            for (stat, values) in [("min", &s.min), ("max", &s.max), ("mean", &s.mean), ("std", &s.std)] {
                row.push(&format!("stats/{name}/{stat}"), Column::F64Lists(vec![values.clone()]));
            }
            row.push(&format!("stats/{name}/count"), Column::I64(vec![s.count.iter().copied().max().unwrap_or(0) as i64]));
        }
        for (k, key) in names.images.iter().enumerate() {
            episode_stats.push((key.to_string(), rec.images[k].stats()));
        }
        let index_cols: Vec<(String, Stats)> = vec![
            ("timestamp".into(), Stats::of(&(0..n).map(|f| (f as f64 / fps) as f32).collect::<Vec<_>>(), 1)),
            ("frame_index".into(), Stats::of(&(0..n).map(|f| f as f32).collect::<Vec<_>>(), 1)),
            ("episode_index".into(), Stats::of(&vec![episode_index as f32; n], 1)),
            ("index".into(), Stats::of(&(from..from + n).map(|f| f as f32).collect::<Vec<_>>(), 1)),
            ("task_index".into(), Stats::of(&vec![task_index as f32; n], 1)),
        ];
        episode_stats.extend(index_cols);
        for (name, s) in episode_stats {
            let merged = match self.stats.get(&name) {
                Some(old) => old.merge(&s),
                None => s,
            };
            self.stats.insert(name, merged);
        }
        // The episode's identity, to simulate it again.
        row.push("libero/task", Column::Str(vec![id.task.clone()]));
        row.push("libero/seed", Column::I64(vec![id.seed as i64]));
        row.push("libero/episode", Column::I64(vec![id.episode as i64]));
        row.push("libero/init_index", Column::I64(vec![id.init_index as i64]));
        row.push("libero/variant", Column::I64(vec![id.variant as i64]));
        row.push("libero/success", Column::I64(vec![id.success as i64]));
        self.rows.push(row);
        self.cells.push((id.task.clone(), id.seed, id.episode));
        let mb = |bytes: f64| bytes / (1024.0 * 1024.0);
        let full = self.data.as_ref().is_some_and(|d| mb(d.size() as f64) >= self.layout.data_mb) || self.videos.iter().flatten().any(|(_, b)| mb(*b as f64) >= self.layout.video_mb);
        if full {
            self.commit()?;
        }
        Ok(())
    }

    /// Finishes the open group's files and makes its episodes visible.
    pub fn commit(&mut self) -> Result<(), WriteError> {
        if self.rows.is_empty() && self.cells.is_empty() {
            return Ok(());
        }
        let group = self.committed.groups;
        if let Some(d) = self.data.take() {
            d.finish()?;
        }
        for v in self.videos.iter_mut() {
            if let Some((f, _)) = v.take() {
                f.finish()?;
            }
        }
        if !self.rows.is_empty() {
            let mut all = Table::default();
            for (name, _) in &self.rows[0].columns {
                let col = concat(self.rows.iter().map(|r| &r.columns.iter().find(|(n, _)| n == name).expect("same columns").1));
                all.push(name, col);
            }
            let path = self.root.join(format!("meta/episodes/{}.parquet", chunk_file(group)));
            std::fs::create_dir_all(path.parent().expect("in a chunk")).map_err(io(&path))?;
            let tmp = path.with_extension("parquet.tmp");
            write(&tmp, &all, HashMap::new())?;
            std::fs::rename(&tmp, &path).map_err(io(&path))?;
        }
        let c = &mut self.committed;
        c.episodes += self.rows.len();
        c.frames += self.rows.iter().map(length_of).sum::<usize>();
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
        self.rows.clear();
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
        let mut tasks = Table::default();
        tasks.push("task_index", Column::I64((0..c.tasks.len() as i64).collect()));
        tasks.push("__index_level_0__", Column::Str(c.tasks.clone()));
        write(&meta.join("tasks.parquet"), &tasks, pandas_index("__index_level_0__", &[("task_index", "int64")]))?;
        let stats: serde_json::Map<String, Value> = c
            .stats_json
            .iter()
            .map(|(k, v)| {
                let mut v = v.clone();
                v.as_object_mut().expect("an object").remove("counts");
                (k.clone(), v)
            })
            .collect();
        std::fs::write(meta.join("stats.json"), serde_json::to_string_pretty(&stats).expect("serializes")).map_err(io(&meta))?;
        std::fs::write(meta.join("info.json"), serde_json::to_string_pretty(&self.info()).expect("serializes")).map_err(io(&meta))?;
        std::fs::write(self.root.join("README.md"), self.card.markdown(&self.layout, c.episodes, c.frames, c.tasks.len())).map_err(io(&self.root))?;
        Ok(())
    }

    /// `meta/info.json`, with LeRobot v3.0's fields.
    fn info(&self) -> Value {
        let l = &self.layout;
        let names = l.keys.names();
        let mut features = serde_json::Map::new();
        for key in names.images {
            features.insert(
                key.into(),
                json!({"dtype": "video", "shape": [l.size, l.size, 3], "names": ["height", "width", "channels"], "info": {
                    "video.height": l.size, "video.width": l.size, "video.codec": "h264", "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": false, "video.fps": l.fps, "video.channels": 3, "has_audio": false}}),
            );
        }
        features.insert(names.state.into(), json!({"dtype": "float32", "shape": [8], "names": ["eef_x", "eef_y", "eef_z", "eef_axis_angle_x", "eef_axis_angle_y", "eef_axis_angle_z", "gripper_qpos_0", "gripper_qpos_1"]}));
        features.insert(names.joints.into(), json!({"dtype": "float32", "shape": [l.joints], "names": (0..l.joints).map(|j| format!("joint_{j}")).collect::<Vec<_>>()}));
        features.insert(names.action.into(), json!({"dtype": "float32", "shape": [7], "names": ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"]}));
        for (k, key) in names.tracks.iter().enumerate() {
            let n = if k < 2 { KEYPOINTS } else { GRID };
            let point = if k < 2 { "keypoint" } else { "grid" };
            let labels: Vec<String> = (0..n).flat_map(|p| ["u", "v", "visible"].map(|c| format!("{point}_{p}_{c}"))).collect();
            features.insert((*key).into(), json!({"dtype": "float32", "shape": [n * 3], "names": labels}));
        }
        for (key, dtype) in [("timestamp", "float32"), ("frame_index", "int64"), ("episode_index", "int64"), ("index", "int64"), ("task_index", "int64")] {
            features.insert(key.into(), json!({"dtype": dtype, "shape": [1], "names": null}));
        }
        let c = &self.committed;
        json!({
            "codebase_version": "v3.0",
            "robot_type": l.robot_type,
            "total_episodes": c.episodes,
            "total_frames": c.frames,
            "total_tasks": c.tasks.len(),
            "chunks_size": CHUNK,
            "data_files_size_in_mb": l.data_mb,
            "video_files_size_in_mb": l.video_mb,
            "fps": l.fps,
            "splits": {"train": format!("0:{}", c.episodes)},
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
            "features": features,
            "libero_integral": {
                "frames": "one per 20 Hz control step: the observation a policy gets, then the action applied to it; fps is a label and never subsamples",
                "images": "upright and mirrored left to right (MuJoCo's render turned by 180 degrees), as openpi's LIBERO converter stores them",
                "tracks": "per point [u, v, visible] in pixels of the stored images (u from their left, v down); u and v are NaN where a point has no pixel, and stats skip them; the wrist grid is anchored anew every 16 steps",
                "joint_state": "arm joint positions, NaN-padded to the widest arm collected",
                "episode_identity": "meta/episodes columns libero/task, libero/seed, libero/episode, libero/init_index, libero/variant, libero/success",
            },
        })
    }
}

fn length_of(row: &Table) -> usize {
    match row.columns.iter().find(|(n, _)| n == "length") {
        Some((_, Column::I64(v))) => v[0] as usize,
        _ => 0,
    }
}

fn concat<'a>(cols: impl Iterator<Item = &'a Column>) -> Column {
    let mut out: Option<Column> = None;
    for c in cols {
        out = Some(match (out, c) {
            (None, c) => c.clone(),
            (Some(Column::F32(mut a)), Column::F32(b)) => {
                a.extend(b);
                Column::F32(a)
            }
            (Some(Column::I64(mut a)), Column::I64(b)) => {
                a.extend(b);
                Column::I64(a)
            }
            (Some(Column::F64Lists(mut a)), Column::F64Lists(b)) => {
                a.extend(b.iter().cloned());
                Column::F64Lists(a)
            }
            (Some(Column::Str(mut a)), Column::Str(b)) => {
                a.extend(b.iter().cloned());
                Column::Str(a)
            }
            (Some(Column::StrLists(mut a)), Column::StrLists(b)) => {
                a.extend(b.iter().cloned());
                Column::StrLists(a)
            }
            (Some(Column::F32s { width, mut values }), Column::F32s { values: b, .. }) => {
                values.extend(b);
                Column::F32s { width, values }
            }
            (Some(a), _) => a,
        });
    }
    out.expect("at least one row")
}

fn stats_from_json(v: &Value) -> Stats {
    let flat = |k: &str| -> Vec<f64> { v[k].as_array().map(|a| a.iter().map(|x| x.as_f64().or_else(|| x[0][0].as_f64()).unwrap_or(f64::NAN)).collect()).unwrap_or_default() };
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

/// Deletes the files of groups from `first` on (a group that was never committed).
fn remove_uncommitted(root: &Path, first: usize) -> Result<(), WriteError> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                let p = e.path();
                if p.is_dir() { walk(&p, out) } else { out.push(p) }
            }
        }
    }
    let mut files = Vec::new();
    for sub in ["data", "videos", "meta/episodes"] {
        walk(&root.join(sub), &mut files);
    }
    for f in files {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let chunk = f.parent().and_then(|p| p.file_name()).and_then(|n| n.to_str()).and_then(|n| n.strip_prefix("chunk-")).and_then(|n| n.parse::<usize>().ok());
        let file = name.strip_prefix("file-").and_then(|n| n.split('.').next()).and_then(|n| n.parse::<usize>().ok());
        if let (Some(c), Some(k)) = (chunk, file)
            && c * CHUNK + k >= first
        {
            std::fs::remove_file(&f).map_err(io(&f))?;
        }
        if name.ends_with(".tmp") {
            std::fs::remove_file(&f).map_err(io(&f))?;
        }
    }
    Ok(())
}
