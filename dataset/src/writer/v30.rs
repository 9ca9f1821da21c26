//! LeRobot v3.0's layout: many episodes per file, files rotating together as a group.
//!
//! ```text
//! data/chunk-000/file-000.parquet        many episodes' frames
//! videos/KEY/chunk-000/file-000.mp4      many episodes' frames of one camera
//! meta/info.json  meta/stats.json  meta/tasks.parquet  meta/episodes/chunk-000/file-000.parquet
//! ```
//!
//! A group's files rotate when the data file passes its size limit or a video file passes its
//! own (LeRobot's 100 and 200 MB by default), as `LeRobotDatasetMetadata._save_episode_metadata`
//! and `_save_episode_video` rotate theirs.

use std::collections::HashMap;
use std::path::Path;

use serde_json::{Value, json};

use super::{CHUNK, Committed, Episode, NUMERIC, WriteError, files_under, io};
use crate::layout::Layout;
use crate::table::{Column, ParquetFile, Table, pandas_index, write};
use crate::video::VideoFile;

fn chunk_file(group: usize) -> String {
    format!("chunk-{:03}/file-{:03}", group / CHUNK, group % CHUNK)
}

/// The open group's files and its episodes' rows of `meta/episodes`.
#[derive(Default)]
pub(super) struct Files {
    data: Option<ParquetFile>,
    /// Per camera: the file and the bytes written into it.
    videos: [Option<(VideoFile, u64)>; 2],
    rows: Vec<Table>,
}

impl super::Files for Files {
    fn remove_uncommitted(&self, root: &Path, c: &Committed) -> Result<(), WriteError> {
        remove_groups_from(root, c.groups)
    }

    fn append(&mut self, root: &Path, layout: &Layout, group: usize, ep: Episode) -> Result<bool, WriteError> {
        let names = layout.keys.names();
        let fps = layout.fps as f64;
        let (chunk, file) = ((group / CHUNK) as i64, (group % CHUNK) as i64);
        if self.data.is_none() {
            let path = root.join(format!("data/{}.parquet", chunk_file(group)));
            std::fs::create_dir_all(path.parent().expect("in a chunk")).map_err(io(&path))?;
            self.data = Some(ParquetFile::create(&path, &ep.frames, HashMap::new())?);
        }
        self.data.as_mut().expect("just opened").append(&ep.frames)?;
        // The episode's row of meta/episodes.
        let mut row = Table::default();
        row.push("episode_index", Column::I64(vec![ep.index as i64]));
        row.push("tasks", Column::StrLists(vec![vec![ep.id.instruction.clone()]]));
        row.push("length", Column::I64(vec![ep.length as i64]));
        row.push("data/chunk_index", Column::I64(vec![chunk]));
        row.push("data/file_index", Column::I64(vec![file]));
        row.push("dataset_from_index", Column::I64(vec![ep.from as i64]));
        row.push("dataset_to_index", Column::I64(vec![(ep.from + ep.length) as i64]));
        for (k, key) in names.images.iter().enumerate() {
            let e = &ep.videos[k];
            if self.videos[k].is_none() {
                let path = root.join(format!("videos/{key}/{}.mp4", chunk_file(group)));
                std::fs::create_dir_all(path.parent().expect("in a chunk")).map_err(io(&path))?;
                self.videos[k] = Some((VideoFile::create(&path, e, layout.fps)?, 0));
            }
            let (video, bytes) = self.videos[k].as_mut().expect("just opened");
            let start = video.append(e)?;
            *bytes += e.frames.iter().map(|(b, _)| b.len() as u64).sum::<u64>();
            row.push(&format!("videos/{key}/chunk_index"), Column::I64(vec![chunk]));
            row.push(&format!("videos/{key}/file_index"), Column::I64(vec![file]));
            row.push(&format!("videos/{key}/from_timestamp"), Column::F32(vec![(start as f64 / fps) as f32]));
            row.push(
                &format!("videos/{key}/to_timestamp"),
                Column::F32(vec![((start + ep.length as u64) as f64 / fps) as f32]),
            );
        }
        row.push("meta/episodes/chunk_index", Column::I64(vec![chunk]));
        row.push("meta/episodes/file_index", Column::I64(vec![file]));
        // Per-episode statistics of the numeric features.
        for (name, s) in &ep.stats[..NUMERIC] {
            for (stat, values) in [("min", &s.min), ("max", &s.max), ("mean", &s.mean), ("std", &s.std)] {
                row.push(&format!("stats/{name}/{stat}"), Column::F64Lists(vec![values.clone()]));
            }
            row.push(
                &format!("stats/{name}/count"),
                Column::I64(vec![s.count.iter().copied().max().unwrap_or(0) as i64]),
            );
        }
        // The episode's identity, to simulate it again.
        let id = ep.id;
        row.push("libero/task", Column::Str(vec![id.task.clone()]));
        row.push("libero/seed", Column::I64(vec![id.seed as i64]));
        row.push("libero/episode", Column::I64(vec![id.episode as i64]));
        row.push("libero/init_index", Column::I64(vec![id.init_index as i64]));
        row.push("libero/variant", Column::I64(vec![id.variant as i64]));
        row.push("libero/success", Column::I64(vec![id.success as i64]));
        self.rows.push(row);
        let mb = |bytes: f64| bytes / (1024.0 * 1024.0);
        Ok(self.data.as_ref().is_some_and(|d| mb(d.size() as f64) >= layout.data_mb)
            || self.videos.iter().flatten().any(|(_, b)| mb(*b as f64) >= layout.video_mb))
    }

    fn finish(&mut self, root: &Path, group: usize, _: &Committed, _: &[String]) -> Result<(), WriteError> {
        if let Some(d) = self.data.take() {
            d.finish()?;
        }
        for v in self.videos.iter_mut() {
            if let Some((f, _)) = v.take() {
                f.finish()?;
            }
        }
        if self.rows.is_empty() {
            return Ok(());
        }
        let mut all = Table::default();
        for (name, _) in &self.rows[0].columns {
            let col =
                concat(self.rows.iter().map(|r| &r.columns.iter().find(|(n, _)| n == name).expect("same columns").1));
            all.push(name, col);
        }
        self.rows.clear();
        let path = root.join(format!("meta/episodes/{}.parquet", chunk_file(group)));
        std::fs::create_dir_all(path.parent().expect("in a chunk")).map_err(io(&path))?;
        let tmp = path.with_extension("parquet.tmp");
        write(&tmp, &all, HashMap::new())?;
        std::fs::rename(&tmp, &path).map_err(io(&path))
    }

    fn write_meta(&self, root: &Path, _: &Layout, c: &Committed) -> Result<(), WriteError> {
        let mut tasks = Table::default();
        tasks.push("task_index", Column::I64((0..c.tasks.len() as i64).collect()));
        tasks.push("__index_level_0__", Column::Str(c.tasks.clone()));
        Ok(write(
            &root.join("meta/tasks.parquet"),
            &tasks,
            pandas_index("__index_level_0__", &[("task_index", "int64")]),
        )?)
    }

    fn info(&self, layout: &Layout, _: &Committed) -> serde_json::Map<String, Value> {
        let v = json!({
            "codebase_version": "v3.0",
            "data_files_size_in_mb": layout.data_mb,
            "video_files_size_in_mb": layout.video_mb,
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        });
        v.as_object().expect("an object").clone()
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

/// Deletes the files of groups from `first` on (a group that was never committed).
fn remove_groups_from(root: &Path, first: usize) -> Result<(), WriteError> {
    for f in ["data", "videos", "meta/episodes"].iter().flat_map(|sub| files_under(&root.join(sub))) {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let chunk = f
            .parent()
            .and_then(|p| p.file_name())
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("chunk-"))
            .and_then(|n| n.parse::<usize>().ok());
        let file = name.strip_prefix("file-").and_then(|n| n.split('.').next()).and_then(|n| n.parse::<usize>().ok());
        let uncommitted = matches!((chunk, file), (Some(c), Some(k)) if c * CHUNK + k >= first);
        if uncommitted || name.ends_with(".tmp") {
            std::fs::remove_file(&f).map_err(io(&f))?;
        }
    }
    Ok(())
}
