//! The simulator: a task's scene built and compiled once ([`build`], [`compiled`]), and one
//! episode's physics on it ([`env`]: reset, state loading by joint name, the 25-substep step
//! with robosuite's OSC_POSE controller from [`control`]), the edits LIBERO and its variants make
//! to the model ([`edit`], [`apply`]) and LIBERO-PRO 2.0's runtime makes ([`stage`]), LIBERO's success predicates and placement samplers, and
//! the stored init states.

pub mod apply;
pub mod build;
pub mod compiled;
pub mod control;
pub mod edit;
pub mod env;
pub mod fault;
#[cfg(test)]
pub(crate) mod fixture;
pub mod init_states;
pub mod messages;
pub mod pickle;
pub mod placement;
pub mod pose;
pub mod predicates;
pub mod stage;

pub use build::{BuildError, build};
pub use compiled::CompiledScene;
pub use env::{Checkpoint, DUMMY_ACTION, Env, EnvError};
pub use init_states::InitStates;
