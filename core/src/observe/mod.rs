//! What is read off a simulation: camera images (and LIBERO-Plus's sensor noise on them), the
//! camera model and visual tracks, the privileged World snapshot, and videos.

pub mod camera;
mod cull;
pub mod gl;
mod layers;
pub mod noise;
pub mod render_lod;
pub mod trace;
pub mod tracks;
pub mod video;
pub mod world;

pub use camera::{Drawing, Renderer};
pub use tracks::Tracker;
