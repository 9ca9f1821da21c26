//! The task side, with no simulator: LIBERO's BDDL dialect, the suite registry and the values of
//! variations.

pub mod bddl;
pub mod goal;
pub mod plus;
pub mod pro2;
pub mod select;
pub mod suite;
mod suite_file;
pub mod variation;

pub use suite::{Registry, Task};
pub use variation::{EpisodeVariation, SceneVariation, Variation};
