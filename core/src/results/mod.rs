//! What a run leaves behind: the run directory (`run.json`, `episodes.jsonl`), statistics and
//! the reports derived from them.

pub mod breakdown;
pub mod compare;
pub mod fingerprint;
pub mod grid;
pub mod lock;
pub mod merge;
pub mod prediction;
pub mod pro2;
pub mod records;
pub mod reference;
pub mod report;
pub mod run_dir;
pub mod stats;
pub mod summary;

pub use records::{EpisodeResult, RunSpec, TaskEntry};
pub use run_dir::RunDir;
