//! A dataset `collect` wrote, read back (either LeRobot version): each episode's identity and
//! per-frame numbers (state, action, tracks), and the images of chosen frames, decoded file by
//! file. What `wm-eval` scores world models on.
//!
//! Frames are found by their dataset-wide index: the MP4 files of a camera, in file-name order,
//! hold the frames in that order (v3.0 appends episodes to a file and rotates files in order;
//! v2.1 has a file per episode), as the parquet files hold the rows.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::{Array, FixedSizeListArray, Float32Array, Int64Array, RecordBatch, StringArray};
use libero_interface::RgbImage;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::Value;

use crate::layout::{Format, Keys, Layout};
use crate::record::KEYPOINTS;
use crate::video::{self, VideoError};
use crate::writer::{Identity, files_under};

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{0}: {1}")]
    File(String, String),
    #[error("{0} is not a dataset collect wrote ({1})")]
    NotADataset(PathBuf, String),
    #[error(transparent)]
    Video(#[from] VideoError),
}

fn file_error(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> ReadError + '_ {
    move |e| ReadError::File(path.display().to_string(), e.to_string())
}

/// One recorded episode's numbers; its images are read with [`Recorded::frames`].
#[derive(Debug, Clone)]
pub struct RecordedEpisode {
    pub index: usize,
    pub identity: Identity,
    /// The dataset-wide index of its first frame.
    pub from: usize,
    /// openpi's 8-D state per frame.
    pub state: Vec<[f32; 8]>,
    pub actions: Vec<[f32; 7]>,
    /// Per frame, the 7 gripper keypoints' `[u, v, visible]` in agentview and in the wrist
    /// view, in pixels of the stored images.
    pub tracks: [Vec<[[f32; 3]; KEYPOINTS]>; 2],
}

impl RecordedEpisode {
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// A dataset opened for reading.
pub struct Recorded {
    pub root: PathBuf,
    pub format: Format,
    /// Image side in pixels.
    pub size: usize,
    pub episodes: Vec<RecordedEpisode>,
    /// How it was collected (`meta/libero-integral.json`): the run spec (`run`: policy, tasks,
    /// seeds, protocol) and the recording settings, for running an episode again.
    pub collection: Value,
    pub layout: Option<Layout>,
    /// Per camera (agentview, wrist), its MP4 files in frame order.
    videos: [Vec<PathBuf>; 2],
}

/// Every file under `dir` ending in `ext`, in name order (none if it does not exist).
fn files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    files_under(dir).into_iter().filter(|p| p.extension().is_some_and(|x| x == ext)).collect()
}

fn batches(path: &Path) -> Result<Vec<RecordBatch>, ReadError> {
    let err = file_error(path);
    let reader = ParquetRecordBatchReaderBuilder::try_new(File::open(path).map_err(|e| err(&e))?)
        .map_err(|e| err(&e))?
        .build()
        .map_err(|e| err(&e))?;
    reader.map(|b| b.map_err(|e| err(&e))).collect()
}

fn column<'a, T: 'static>(b: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a T, ReadError> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| ReadError::File(path.display().to_string(), format!("no column '{name}' of the expected type")))
}

/// A `fixed_size_list<float>[N]` column's rows.
fn rows<const N: usize>(b: &RecordBatch, name: &str, path: &Path) -> Result<Vec<[f32; N]>, ReadError> {
    let list: &FixedSizeListArray = column(b, name, path)?;
    let values = list.values().as_any().downcast_ref::<Float32Array>().filter(|_| list.value_length() as usize == N);
    let values = values
        .ok_or_else(|| ReadError::File(path.display().to_string(), format!("'{name}' is not {N} floats per row")))?;
    Ok(values.values().chunks_exact(N).map(|c| c.try_into().expect("N values")).collect())
}

impl Recorded {
    pub fn open(root: &Path) -> Result<Recorded, ReadError> {
        let not = |why: &str| ReadError::NotADataset(root.to_path_buf(), why.to_string());
        let info_path = root.join("meta/info.json");
        let info: Value =
            serde_json::from_str(&std::fs::read_to_string(&info_path).map_err(|_| not("no meta/info.json"))?)
                .map_err(|e| file_error(&info_path)(&e))?;
        let format = match info["codebase_version"].as_str() {
            Some("v3.0") => Format::V30,
            Some("v2.1") => Format::V21,
            other => return Err(not(&format!("codebase_version {other:?}, expected v3.0 or v2.1"))),
        };
        let keys = if info["features"].get("observation.state").is_some() { Keys::Lerobot } else { Keys::Openpi };
        let names = keys.names();
        let size = info["features"][names.images[0]]["shape"][0]
            .as_u64()
            .ok_or_else(|| not("no image shape in info.json"))? as usize;
        let identities = identities(root, format)?;
        let mut episodes: BTreeMap<usize, RecordedEpisode> = BTreeMap::new();
        let mut index = 0;
        for path in files(&root.join("data"), "parquet") {
            for b in batches(&path)? {
                let ep: &Int64Array = column(&b, "episode_index", &path)?;
                let (state, actions) = (rows::<8>(&b, names.state, &path)?, rows::<7>(&b, names.action, &path)?);
                let tracks = [
                    rows::<{ KEYPOINTS * 3 }>(&b, names.tracks[0], &path)?,
                    rows::<{ KEYPOINTS * 3 }>(&b, names.tracks[1], &path)?,
                ];
                for r in 0..b.num_rows() {
                    let i = ep.value(r) as usize;
                    let identity = identities
                        .get(&i)
                        .cloned()
                        .ok_or_else(|| not(&format!("episode {i} has frames but no metadata")))?;
                    let e = episodes.entry(i).or_insert_with(|| RecordedEpisode {
                        index: i,
                        identity,
                        from: index,
                        state: vec![],
                        actions: vec![],
                        tracks: [vec![], vec![]],
                    });
                    e.state.push(state[r]);
                    e.actions.push(actions[r]);
                    for v in 0..2 {
                        e.tracks[v].push(std::array::from_fn(|k| std::array::from_fn(|c| tracks[v][r][3 * k + c])));
                    }
                    index += 1;
                }
            }
        }
        let videos = names.images.map(|key| match format {
            Format::V30 => files(&root.join("videos").join(key), "mp4"),
            Format::V21 => files(&root.join("videos"), "mp4")
                .into_iter()
                .filter(|p| p.parent().and_then(|d| d.file_name()).is_some_and(|d| d == key))
                .collect(),
        });
        let state: Value = std::fs::read_to_string(root.join("meta/libero-integral.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        let layout = serde_json::from_value(state["layout"].clone()).ok();
        Ok(Recorded {
            root: root.to_path_buf(),
            format,
            size,
            episodes: episodes.into_values().collect(),
            collection: state["spec"].clone(),
            layout,
            videos,
        })
    }

    /// The stored images (upright and mirrored, as `collect` stores them) of the frames at the
    /// dataset-wide indices `wanted`, per camera (agentview, wrist).
    pub fn frames(&self, wanted: &BTreeSet<usize>) -> Result<[BTreeMap<usize, RgbImage>; 2], ReadError> {
        let mut out = [BTreeMap::new(), BTreeMap::new()];
        for (v, files) in self.videos.iter().enumerate() {
            let mut from = 0;
            for path in files {
                let n = video::decode_frames(path, |i, img| {
                    if wanted.contains(&(from + i)) {
                        out[v].insert(from + i, img);
                    }
                    Ok(())
                })?;
                from += n;
                if wanted.last().is_some_and(|last| *last < from) {
                    break;
                }
            }
            if let Some(missing) = wanted.iter().find(|i| !out[v].contains_key(i)) {
                let names: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
                return Err(ReadError::File(
                    self.root.display().to_string(),
                    format!(
                        "frame {missing} of the {} view is in none of its videos ({from} frames in {}); a video file is missing or cut short",
                        libero_interface::View::ALL[v],
                        if names.is_empty() { "no file".to_string() } else { names.join(", ") }
                    ),
                ));
            }
        }
        Ok(out)
    }
}

/// Each episode's identity from its metadata (v3.0: `meta/episodes` parquet; v2.1:
/// `meta/episodes.jsonl`).
fn identities(root: &Path, format: Format) -> Result<BTreeMap<usize, Identity>, ReadError> {
    let mut out = BTreeMap::new();
    match format {
        Format::V30 => {
            for path in files(&root.join("meta/episodes"), "parquet") {
                for b in batches(&path)? {
                    let int = |name: &str| column::<Int64Array>(&b, name, &path);
                    let (index, seed, episode, init, variant, success) = (
                        int("episode_index")?,
                        int("libero/seed")?,
                        int("libero/episode")?,
                        int("libero/init_index")?,
                        int("libero/variant")?,
                        int("libero/success")?,
                    );
                    let task: &StringArray = column(&b, "libero/task", &path)?;
                    let tasks: &arrow_array::ListArray = column(&b, "tasks", &path)?;
                    for r in 0..b.num_rows() {
                        let list = tasks.value(r);
                        let instruction = list
                            .as_any()
                            .downcast_ref::<StringArray>()
                            .filter(|s| !s.is_empty())
                            .map(|s| s.value(0).to_string());
                        let identity = Identity {
                            task: task.value(r).to_string(),
                            instruction: instruction.unwrap_or_default(),
                            seed: seed.value(r) as u64,
                            episode: episode.value(r) as usize,
                            init_index: init.value(r) as usize,
                            variant: variant.value(r) as usize,
                            success: success.value(r) != 0,
                        };
                        out.insert(index.value(r) as usize, identity);
                    }
                }
            }
        }
        Format::V21 => {
            let path = root.join("meta/episodes.jsonl");
            let text = std::fs::read_to_string(&path).map_err(|e| file_error(&path)(&e))?;
            for line in text.lines().filter(|l| !l.trim().is_empty()) {
                let v: Value = serde_json::from_str(line).map_err(|e| file_error(&path)(&e))?;
                let int = |k: &str| {
                    v[k].as_u64()
                        .ok_or_else(|| ReadError::File(path.display().to_string(), format!("a line without '{k}'")))
                };
                let i = int("episode_index")? as usize;
                let identity = Identity {
                    task: v["libero/task"].as_str().unwrap_or_default().to_string(),
                    instruction: v["tasks"][0].as_str().unwrap_or_default().to_string(),
                    seed: int("libero/seed")?,
                    episode: int("libero/episode")? as usize,
                    init_index: int("libero/init_index")? as usize,
                    variant: int("libero/variant")? as usize,
                    success: int("libero/success")? != 0,
                };
                out.insert(i, identity);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{GRID, Recording};
    use crate::stats::ImageSampler;
    use crate::video::EpisodeEncoder;
    use crate::writer::{Card, DatasetWriter, Layout};

    fn image(t: usize, shade: u8) -> RgbImage {
        let data = (0..32 * 32).flat_map(|i| [(i % 32 * 4) as u8, shade, (t * 20) as u8]).collect();
        RgbImage { width: 32, height: 32, data }
    }

    fn recording(frames: usize, first: f32) -> Recording {
        let mut r = Recording {
            frames,
            images: vec![ImageSampler::default(), ImageSampler::default()],
            ..Recording::default()
        };
        for (k, shade) in [40u8, 200].into_iter().enumerate() {
            let mut e = EpisodeEncoder::new(32, 32, 20.0).unwrap();
            for t in 0..frames {
                e.push(&image(t, shade)).unwrap();
                r.images[k].add(t, &image(t, shade));
            }
            r.videos.push(e.finish());
        }
        for t in 0..frames {
            r.state.extend((0..8).map(|d| first + t as f32 + d as f32 / 10.0));
            r.joint_state.extend([0.0; 7]);
            r.action.extend((0..7).map(|d| -(first + t as f32) - d as f32 / 10.0));
            r.tracks[0].extend((0..KEYPOINTS * 3).map(|c| c as f32 + t as f32));
            r.tracks[1].extend((0..KEYPOINTS * 3).map(|c| -(c as f32)));
            r.tracks[2].extend(vec![f32::NAN; GRID * 3]);
        }
        r
    }

    #[test]
    fn what_collect_writes_reads_back_in_both_versions() {
        for format in [Format::V30, Format::V21] {
            let root = std::env::temp_dir().join(format!("read-{}-{format:?}", std::process::id()));
            let _ = std::fs::remove_dir_all(&root);
            let layout = Layout {
                format,
                keys: Keys::Openpi,
                size: 32,
                fps: 20,
                joints: 7,
                robot_type: "panda".into(),
                data_mb: 100.0,
                video_mb: 100.0,
            };
            let mut w =
                DatasetWriter::open(&root, layout, serde_json::json!({"run": 1}), Card::default(), false).unwrap();
            let id = |episode: usize| Identity {
                task: "libero_10/t".into(),
                instruction: "put it there".into(),
                seed: 7,
                episode,
                init_index: episode + 3,
                variant: 0,
                success: episode == 1,
            };
            w.append(&recording(4, 0.0), &id(0)).unwrap();
            w.append(&recording(3, 100.0), &id(1)).unwrap();
            w.commit().unwrap();
            let d = Recorded::open(&root).unwrap();
            assert_eq!((d.format, d.size, d.episodes.len()), (format, 32, 2));
            assert_eq!(
                (d.collection.clone(), d.layout.as_ref().map(|l| l.joints)),
                (serde_json::json!({"run": 1}), Some(7))
            );
            let e = &d.episodes[1];
            assert_eq!((e.index, e.from, e.len(), &e.identity), (1, 4, 3, &id(1)));
            assert_eq!(e.state[2][1], 102.1);
            assert_eq!(e.actions[0][6], -100.6);
            assert_eq!(e.tracks[0][1][2], [7.0, 8.0, 9.0]);
            let frames = d.frames(&BTreeSet::from([1, 5])).unwrap();
            let psnr = |a: &RgbImage, b: &RgbImage| {
                let mse = a.data.iter().zip(&b.data).map(|(x, y)| (*x as f64 - *y as f64).powi(2)).sum::<f64>()
                    / a.data.len() as f64;
                10.0 * (255.0f64.powi(2) / mse.max(1e-9)).log10()
            };
            assert!(
                psnr(&frames[0][&1], &image(1, 40)) > 35.0 && psnr(&frames[1][&5], &image(1, 200)) > 35.0,
                "{format:?}"
            );
            assert!(d.frames(&BTreeSet::from([7])).is_err());
            std::fs::remove_dir_all(&root).unwrap();
        }
    }
}
