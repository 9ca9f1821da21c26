//! One module per command: its clap `Args` and its `exec`.

pub mod bench;
pub mod calibrate;
pub mod check;
pub mod collect;
pub mod compare;
pub mod eval;
pub mod gpus;
pub mod merge;
pub mod policies;
pub mod render;
pub mod report;
pub mod rollout;
pub mod tasks;
pub mod verify;
pub mod wm_eval;
