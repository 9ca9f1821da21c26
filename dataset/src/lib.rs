//! Training data: episodes run by a policy (the scripted expert by default) over any suite,
//! with both cameras, the state, the actions and the ground-truth tracks, written as a LeRobot
//! v3.0 dataset that LeRobot's own loader reads. Data flows: `collect` runs episodes with a
//! `record::Recorder` watching each, and hands them in grid order to `writer::DatasetWriter`,
//! which writes frames through `table` (parquet) and `video` (H.264 in MP4), statistics from
//! `stats`, and the metadata. `read` reads a dataset back (for `wm-eval`).

pub mod card;
pub mod collect;
pub mod layout;
pub mod read;
pub mod record;
pub mod stats;
pub mod table;
pub mod video;
pub mod writer;
