//! Running episodes: the one episode start ([`start`]), LIBERO's protocol ([`episode`]), the
//! simulator lent to oracles ([`sandbox`]), the worker pool ([`pool`]) and what a worker keeps
//! across tasks ([`scenes`]), the one episode runner with its sinks ([`runner`]), evaluation on
//! it ([`eval`]) and per-episode exports ([`export`]); the premises of init states ([`premises`]);
//! perturbations during an episode as data ([`perturb`]).

pub mod availability;
pub mod episode;
pub mod eval;
pub mod export;
pub mod perturb;
pub mod pool;
pub mod premises;
pub mod preset;
pub mod runner;
pub mod sandbox;
pub mod scenes;
pub mod start;

pub use episode::{Outcome, Protocol};
pub use start::{Start, Started, load, start};
