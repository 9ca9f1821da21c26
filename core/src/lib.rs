//! The simulator core of libero-integral. Data flows down this list and never back up:
//!
//! - [`data`]: the data root (LIBERO's, LIBERO-PRO's and robosuite's pinned PyPI packages);
//! - [`task`]: what a task is, with no simulator: BDDL, suites, variation values;
//! - [`scene`]: a task's problem composed into MJCF as robosuite composes it;
//! - [`sim`]: the compiled scene and one episode's physics (controller, predicates, samplers);
//! - [`observe`]: what is read off a simulation: cameras, tracks, the World snapshot, noise;
//! - [`run`]: one episode start, LIBERO's protocol, the worker pool and the evaluation runner;
//! - [`results`]: the run directory, statistics and reports;
//! - [`verify`]: this installation checked against Python LIBERO's recorded behaviour;
//! - [`audit`]: each variant task checked to change what its family claims, and nothing else.
//!
//! The core depends on no concrete policy or world model: those come in through the
//! `libero-interface` traits, wired by the `libero-integral` binary.

pub mod audit;
pub mod bench;
pub mod calibrate;
pub mod data;
pub mod error;
pub mod observe;
pub mod results;
pub mod run;
pub mod scene;
pub mod sim;
pub mod task;
pub mod verify;
