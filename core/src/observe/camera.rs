//! Offscreen cameras: LIBERO's `agentview` and the wrist camera, rendered headless through EGL
//! (Mesa's llvmpipe on machines without a GPU), returned upright.

use std::sync::Arc;

use libero_interface::RgbImage;
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;
use serde::Serialize;

use crate::sim::env::Env;
use crate::observe::noise::{EpisodeNoise, NoiseStream};
use crate::observe::render_lod::RenderLod;

#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("cannot start headless OpenGL (EGL): {0}; install libegl1 libegl-mesa0 libgl1-mesa-dri")]
    Gl(String),
    #[error("unknown camera '{0}' (cameras: agentview, wrist)")]
    Unknown(String),
    #[error("image size {0} is outside 1..={1}")]
    Size(usize, usize),
}

/// The benchmark's camera names, and the MuJoCo camera each one is.
pub const CAMERAS: &[&str] = &["agentview", "wrist"];

/// The MuJoCo camera of a benchmark camera name (resolved when the scene was compiled).
pub fn mujoco_camera(env: &Env, name: &str) -> Result<usize, CameraError> {
    match name {
        "agentview" => Ok(env.compiled.index.agentview_camera),
        "wrist" => Ok(env.compiled.index.wrist_camera),
        other => Err(CameraError::Unknown(other.to_string())),
    }
}

/// Camera pose and intrinsics, as the rollout trace reports them.
#[derive(Debug, Clone, Serialize)]
pub struct CameraInfo {
    pub pos: [f64; 3],
    /// Row-major; the columns are the camera's x, y, z axes (it looks along -z).
    pub xmat: [f64; 9],
    pub fovy: f64,
    pub width: usize,
    pub height: usize,
}

pub fn camera_info(env: &Env, name: &str, size: usize) -> Result<CameraInfo, CameraError> {
    let id = mujoco_camera(env, name)?;
    Ok(CameraInfo {
        pos: env.data().cam_xpos()[id],
        xmat: env.data().cam_xmat()[id],
        fovy: env.model().cam_fovy()[id],
        width: size,
        height: size,
    })
}

/// One GL context and scene for an environment's model; cameras are switched per render.
pub struct Renderer {
    inner: MjRenderer<Arc<MjModel>>,
    model: Arc<MjModel>,
    /// This renderer's number, to know whether its GL context is the thread's current one.
    id: u64,
    size: usize,
    /// LIBERO-Plus's sensor noise on agentview images, for the episode it is set for.
    agentview_noise: Option<NoiseStream>,
}

impl Renderer {
    /// `size` must not exceed the offscreen size the scene was compiled with.
    pub fn new(env: &Env, size: usize) -> Result<Self, CameraError> {
        Self::with_mesh_error(env, size, 0.0)
    }

    /// Drawing meshes simplified to `error_m` metres ([`crate::observe::render_lod`]; 0 draws LIBERO's
    /// exact meshes, the default everywhere policies see images): the speed–fidelity trade that
    /// `bench --mesh-error` and `render --mesh-error` measure.
    pub fn with_mesh_error(env: &Env, size: usize, error_m: f32) -> Result<Self, CameraError> {
        let lod = RenderLod::build(env.model().ffi(), error_m);
        let max = env.model().vis().global.offwidth as usize;
        if size == 0 || size > max {
            return Err(CameraError::Size(size, max));
        }
        let build = || MjRenderer::builder().width(size as u32).height(size as u32).rgb(true).build(env.model().clone());
        // SAFETY: the Env's own model copy, which nothing else reads while the context is made.
        let mut inner = unsafe { lod.with_simplified(env.model_ptr(), build) }.map_err(|e| CameraError::Gl(e.to_string()))?;
        // robosuite renders visual geoms only (group 1); collision geoms (group 0) stay hidden.
        inner.opts_mut().geomgroup[0] = 0;
        let id = NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        CURRENT.set(id);
        Ok(Renderer { inner, model: env.model().clone(), id, size, agentview_noise: None })
    }

    pub fn size(&self) -> usize {
        self.size
    }

    /// Corrupts the agentview images rendered from now on (an episode's sensor-noise variation;
    /// `None` for clean images).
    pub fn set_agentview_noise(&mut self, noise: Option<EpisodeNoise>) {
        self.agentview_noise = noise.map(EpisodeNoise::stream);
    }

    /// Renders `name` from the environment's current kinematics, upright.
    pub fn render(&mut self, env: &mut Env, name: &str) -> Result<RgbImage, CameraError> {
        let id = mujoco_camera(env, name)?;
        self.inner.set_camera(MjvCamera::new_fixed(id as u32));
        self.inner.sync(env.data_mut());
        CURRENT.set(self.id);
        let raw = self.inner.rgb_flat().expect("RGB rendering is enabled");
        // LIBERO-Plus corrupts the image as robosuite returns it, in OpenGL's row order.
        let noisy = match &mut self.agentview_noise {
            Some(noise) if name == "agentview" => Some(noise.apply(&RgbImage { width: self.size, height: self.size, data: raw.to_vec() }).data),
            _ => None,
        };
        let raw = noisy.as_deref().unwrap_or(raw);
        let row = self.size * 3;
        // OpenGL's first row is the bottom of the image.
        let mut data = Vec::with_capacity(raw.len());
        for r in (0..self.size).rev() {
            data.extend_from_slice(&raw[r * row..(r + 1) * row]);
        }
        Ok(RgbImage { width: self.size, height: self.size, data })
    }
}

static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

thread_local! {
    /// The renderer whose GL context this thread last made current (0: none known).
    static CURRENT: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

impl Drop for Renderer {
    /// mujoco-rs frees MuJoCo's GL context (`mjr_freeContext`) without first making its own
    /// OpenGL context current. A renderer dropped while another renderer of the same thread is
    /// current would delete that one's framebuffers and textures, since object names are per
    /// context and start alike: the other then draws black (`env = make(...)` in a Python loop
    /// did this). Then, and only then, one draw makes this renderer's context current before it
    /// is freed.
    fn drop(&mut self) {
        if CURRENT.get() != self.id {
            let mut data = MjData::new(self.model.clone());
            self.inner.sync(&mut data);
        }
        CURRENT.set(0);
    }
}

pub fn write_png(image: &RgbImage, path: &std::path::Path) -> std::io::Result<()> {
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(file, image.width as u32, image.height as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(std::io::Error::other)?;
    w.write_image_data(&image.data).map_err(std::io::Error::other)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::fixture;

    #[test]
    fn dropping_a_renderer_leaves_another_of_its_thread_drawing() {
        let mut env = fixture::env(0.0);
        let mut first = Renderer::new(&env, 32).unwrap();
        let expected = first.render(&mut env, "agentview").unwrap();
        assert!(expected.data.iter().any(|&v| v > 0), "the fixture's agentview is not black");
        // The second renderer's context is current when the first is dropped.
        let mut second = Renderer::new(&env, 32).unwrap();
        drop(first);
        assert_eq!(second.render(&mut env, "agentview").unwrap(), expected);
    }
}
