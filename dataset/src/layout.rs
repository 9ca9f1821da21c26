//! A dataset's fixed settings: the LeRobot version, feature names (openpi's or LeRobot's), image
//! size, the fps label, the joint-state width, file size limits; and the features they give.

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::record::{GRID, KEYPOINTS};

/// LeRobot's dataset layout version.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Format {
    /// v3.0: many episodes per parquet and MP4 file (LeRobot >= 0.4).
    V30,
    /// v2.1: one parquet and one MP4 file per episode (LeRobot 0.1-0.3, GR00T).
    V21,
}

impl Format {
    fn v30() -> Format {
        Format::V30
    }

    /// Where an episode's metadata (and so its identity) is kept.
    pub(crate) fn episodes_meta(self) -> &'static str {
        match self {
            Format::V30 => "meta/episodes columns",
            Format::V21 => "meta/episodes.jsonl fields",
        }
    }
}

/// Feature names: openpi's LIBERO dataset's, or LeRobot's LIBERO copies'.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Keys {
    Openpi,
    Lerobot,
}

pub(crate) struct Names {
    pub images: [&'static str; 2],
    pub state: &'static str,
    pub joints: &'static str,
    pub action: &'static str,
    pub tracks: [&'static str; 3],
}

impl Keys {
    pub(crate) fn names(self) -> Names {
        match self {
            Keys::Openpi => Names {
                images: ["image", "wrist_image"],
                state: "state",
                joints: "joint_state",
                action: "actions",
                tracks: ["tracks.agentview", "tracks.wrist", "tracks.wrist_grid"],
            },
            Keys::Lerobot => Names {
                images: ["observation.images.image", "observation.images.wrist_image"],
                state: "observation.state",
                joints: "observation.joint_state",
                action: "action",
                tracks: ["observation.tracks.agentview", "observation.tracks.wrist", "observation.tracks.wrist_grid"],
            },
        }
    }
}

/// How the dataset is laid out (fixed for a dataset: a resumed collection must match it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// Absent in datasets collected before v2.1 was built: those are v3.0.
    #[serde(default = "Format::v30")]
    pub format: Format,
    pub keys: Keys,
    pub size: usize,
    /// The label in `info.json`; frames are always the 20 Hz control steps.
    pub fps: u32,
    /// Joint-state width: the widest arm of the collected tasks (narrower ones NaN-padded).
    pub joints: usize,
    pub robot_type: String,
    pub data_mb: f64,
    pub video_mb: f64,
}

impl Layout {
    /// `info.json`'s `features`: the videos, the numeric features and LeRobot's index columns.
    pub(crate) fn features(&self) -> serde_json::Map<String, Value> {
        let names = self.keys.names();
        let mut features = serde_json::Map::new();
        for key in names.images {
            features.insert(
                key.into(),
                json!({"dtype": "video", "shape": [self.size, self.size, 3], "names": ["height", "width", "channels"], "info": {
                    "video.height": self.size, "video.width": self.size, "video.codec": "h264", "video.pix_fmt": "yuv420p",
                    "video.is_depth_map": false, "video.fps": self.fps, "video.channels": 3, "has_audio": false}}),
            );
        }
        features.insert(names.state.into(), json!({"dtype": "float32", "shape": [8], "names": ["eef_x", "eef_y", "eef_z", "eef_axis_angle_x", "eef_axis_angle_y", "eef_axis_angle_z", "gripper_qpos_0", "gripper_qpos_1"]}));
        features.insert(names.joints.into(), json!({"dtype": "float32", "shape": [self.joints], "names": (0..self.joints).map(|j| format!("joint_{j}")).collect::<Vec<_>>()}));
        features.insert(names.action.into(), json!({"dtype": "float32", "shape": [7], "names": ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"]}));
        for (k, key) in names.tracks.iter().enumerate() {
            let (n, point) = if k < 2 { (KEYPOINTS, "keypoint") } else { (GRID, "grid") };
            let labels: Vec<String> =
                (0..n).flat_map(|p| ["u", "v", "visible"].map(|c| format!("{point}_{p}_{c}"))).collect();
            features.insert((*key).into(), json!({"dtype": "float32", "shape": [n * 3], "names": labels}));
        }
        for (key, dtype) in [
            ("timestamp", "float32"),
            ("frame_index", "int64"),
            ("episode_index", "int64"),
            ("index", "int64"),
            ("task_index", "int64"),
        ] {
            features.insert(key.into(), json!({"dtype": dtype, "shape": [1], "names": null}));
        }
        features
    }
}
