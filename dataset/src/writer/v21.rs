//! LeRobot v2.1's layout: a parquet and an MP4 file per episode, the metadata in JSON lines, as
//! LeRobot 0.3's `lerobot/datasets/utils.py` names them (`DEFAULT_PARQUET_PATH`,
//! `DEFAULT_VIDEO_PATH`, `EPISODES_PATH`, `EPISODES_STATS_PATH`, `TASKS_PATH`):
//!
//! ```text
//! data/chunk-000/episode_000000.parquet
//! videos/chunk-000/KEY/episode_000000.mp4
//! meta/info.json  meta/stats.json  meta/tasks.jsonl  meta/episodes.jsonl  meta/episodes_stats.jsonl
//! meta/modality.json      GR00T's description of the state, action, cameras and instruction
//! ```
//!
//! Every episode is a group of its own. LeRobot 0.3 does not read `stats.json` of a v2.1
//! dataset: it aggregates `episodes_stats.jsonl` (`aggregate_stats`), weighting each episode by
//! its frame count, so a track point no frame of an episode sees enters that episode's mean as
//! 0. `stats.json`, written for the tools that read it, skips those frames exactly.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use super::{CHUNK, Committed, Episode, WriteError, files_under, io};
use crate::layout::Layout;
use crate::table::write;
use crate::video::VideoFile;

const EPISODES: &str = "meta/episodes.jsonl";
const EPISODES_STATS: &str = "meta/episodes_stats.jsonl";
const TASKS: &str = "meta/tasks.jsonl";

fn data_path(root: &Path, episode: usize) -> PathBuf {
    root.join(format!("data/chunk-{:03}/episode_{episode:06}.parquet", episode / CHUNK))
}

fn video_path(root: &Path, key: &str, episode: usize) -> PathBuf {
    root.join(format!("videos/chunk-{:03}/{key}/episode_{episode:06}.mp4", episode / CHUNK))
}

/// The open episode's lines of `episodes.jsonl` and `episodes_stats.jsonl`.
#[derive(Default)]
pub(super) struct Files {
    lines: Option<(Value, Value)>,
}

impl super::Files for Files {
    fn remove_uncommitted(&self, root: &Path, c: &Committed) -> Result<(), WriteError> {
        remove_episodes_from(root, c.episodes)?;
        for (file, lines) in [(EPISODES, c.episodes), (EPISODES_STATS, c.episodes), (TASKS, c.tasks.len())] {
            keep_lines(&root.join(file), lines)?;
        }
        Ok(())
    }

    fn append(&mut self, root: &Path, layout: &Layout, _: usize, ep: Episode) -> Result<bool, WriteError> {
        let names = layout.keys.names();
        let path = data_path(root, ep.index);
        std::fs::create_dir_all(path.parent().expect("in a chunk")).map_err(io(&path))?;
        write(&path, &ep.frames, HashMap::new())?;
        for (k, key) in names.images.iter().enumerate() {
            let path = video_path(root, key, ep.index);
            std::fs::create_dir_all(path.parent().expect("in a chunk")).map_err(io(&path))?;
            let mut video = VideoFile::create(&path, &ep.videos[k], layout.fps)?;
            video.append(&ep.videos[k])?;
            video.finish()?;
        }
        let id = ep.id;
        let episode = json!({
            "episode_index": ep.index, "tasks": [id.instruction], "length": ep.length,
            // The episode's identity, to simulate it again.
            "libero/task": id.task, "libero/seed": id.seed, "libero/episode": id.episode,
            "libero/init_index": id.init_index, "libero/variant": id.variant, "libero/success": id.success as i64,
        });
        // v2.1's statistics: min, max, mean, std and count (quantiles came with v3.0).
        let stats: serde_json::Map<String, Value> = ep
            .stats
            .iter()
            .map(|(name, s)| {
                let full = s.to_json(names.images.contains(&name.as_str()));
                let v21: serde_json::Map<String, Value> =
                    ["min", "max", "mean", "std", "count"].iter().map(|k| (k.to_string(), full[*k].clone())).collect();
                (name.clone(), Value::Object(v21))
            })
            .collect();
        self.lines = Some((episode, json!({"episode_index": ep.index, "stats": stats})));
        Ok(true)
    }

    fn finish(&mut self, root: &Path, _: usize, c: &Committed, new_tasks: &[String]) -> Result<(), WriteError> {
        if let Some((episode, stats)) = self.lines.take() {
            append_lines(&root.join(EPISODES), &[episode])?;
            append_lines(&root.join(EPISODES_STATS), &[stats])?;
        }
        let tasks: Vec<Value> =
            new_tasks.iter().enumerate().map(|(i, t)| json!({"task_index": c.tasks.len() + i, "task": t})).collect();
        append_lines(&root.join(TASKS), &tasks)
    }

    /// GR00T's `meta/modality.json` (its LeRobot flavour): which components of the state and
    /// action are which, the cameras, and the instruction.
    fn write_meta(&self, root: &Path, layout: &Layout, _: &Committed) -> Result<(), WriteError> {
        let names = layout.keys.names();
        let part = |key: &str, start: usize, end: usize| json!({"start": start, "end": end, "original_key": key});
        let modality = json!({
            "state": {"eef_position": part(names.state, 0, 3), "eef_axis_angle": part(names.state, 3, 6), "gripper_qpos": part(names.state, 6, 8)},
            "action": {"eef_delta_position": part(names.action, 0, 3), "eef_delta_rotation": part(names.action, 3, 6), "gripper": part(names.action, 6, 7)},
            "video": {"agentview": {"original_key": names.images[0]}, "wrist": {"original_key": names.images[1]}},
            "annotation": {"human.task_description": {"original_key": "task_index"}},
        });
        let path = root.join("meta/modality.json");
        std::fs::write(&path, serde_json::to_string_pretty(&modality).expect("serializes")).map_err(io(&path))
    }

    fn info(&self, _: &Layout, c: &Committed) -> serde_json::Map<String, Value> {
        let v = json!({
            "codebase_version": "v2.1",
            "total_videos": 2 * c.episodes,
            "total_chunks": c.episodes.div_ceil(CHUNK),
            "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
            "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
        });
        v.as_object().expect("an object").clone()
    }
}

fn append_lines(path: &Path, lines: &[Value]) -> Result<(), WriteError> {
    if lines.is_empty() {
        return Ok(());
    }
    std::fs::create_dir_all(path.parent().expect("in meta")).map_err(io(path))?;
    let mut text = String::new();
    for line in lines {
        text.push_str(&serde_json::to_string(line).expect("serializes"));
        text.push('\n');
    }
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(io(path))?;
    f.write_all(text.as_bytes()).map_err(io(path))
}

/// Cuts a JSON-lines file back to its first `n` lines (those committed).
fn keep_lines(path: &Path, n: usize) -> Result<(), WriteError> {
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(()) };
    let kept: String = text.split_inclusive('\n').take(n).filter(|l| l.ends_with('\n')).collect();
    if kept.len() == text.len() {
        return Ok(());
    }
    let tmp = path.with_extension("jsonl.tmp");
    std::fs::write(&tmp, kept).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// Deletes the data and video files of episodes from `first` on (never committed).
fn remove_episodes_from(root: &Path, first: usize) -> Result<(), WriteError> {
    for f in files_under(&root.join("data")).into_iter().chain(files_under(&root.join("videos"))) {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let episode =
            name.strip_prefix("episode_").and_then(|n| n.split('.').next()).and_then(|n| n.parse::<usize>().ok());
        if episode.is_some_and(|e| e >= first) || name.ends_with(".tmp") {
            std::fs::remove_file(&f).map_err(io(&f))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resuming_cuts_json_lines_back_to_what_was_committed_torn_lines_included() {
        let dir = std::env::temp_dir().join(format!("v21-lines-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("episodes.jsonl");
        append_lines(&path, &[json!({"episode_index": 0}), json!({"episode_index": 1})]).unwrap();
        std::fs::OpenOptions::new().append(true).open(&path).unwrap().write_all(b"{\"episode_in").unwrap();
        keep_lines(&path, 2).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"episode_index\":0}\n{\"episode_index\":1}\n");
        keep_lines(&path, 1).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"episode_index\":0}\n");
        keep_lines(&dir.join("absent.jsonl"), 0).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
