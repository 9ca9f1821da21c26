//! A dataset's fixed settings: feature names (openpi's or LeRobot's), image size, the fps
//! label, the joint-state width, file size limits.

use serde::{Deserialize, Serialize};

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
