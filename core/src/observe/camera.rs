//! Offscreen cameras: LIBERO's `agentview` and the wrist camera, rendered headless through EGL
//! (`observe::gl`: Mesa's llvmpipe on machines without a GPU, or a chosen GPU), returned upright;
//! a fixed camera's static part drawn once (`observe::layers`).

use std::sync::Arc;

use libero_interface::{RgbImage, View};
use mujoco_rs::prelude::*;
use serde::Serialize;

use crate::observe::cull;
use crate::observe::gl::{GlContext, GlError};
use crate::observe::layers::Layers;
use crate::observe::noise::{EpisodeNoise, NoiseStream};
use crate::observe::render_lod::RenderLod;
use crate::sim::env::Env;

#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error(transparent)]
    Gl(#[from] GlError),
    #[error("unknown camera '{0}' (cameras: agentview, wrist)")]
    Unknown(String),
    #[error("image size {0} is outside 1..={1}")]
    Size(usize, usize),
    #[error("a capture of {0} geoms does not fit this renderer's scene ({1}): it was taken of another model")]
    Capture(usize, usize),
    #[error("images drawn when read need a model without skins or flexes (LIBERO's have none)")]
    Skins,
}

/// The MuJoCo camera of a view's name (resolved when the scene was compiled).
pub fn mujoco_camera(env: &Env, name: &str) -> Result<usize, CameraError> {
    match name.parse::<View>().map_err(|_| CameraError::Unknown(name.to_string()))? {
        View::Agentview => Ok(env.compiled.index.agentview_camera),
        View::Wrist => Ok(env.compiled.index.wrist_camera),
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

/// How a renderer draws: both settings change speed, and only `mesh_error_m` changes pixels.
#[derive(Debug, Clone, Copy, Default)]
pub struct Drawing {
    /// Meshes simplified to this many metres ([`crate::observe::render_lod`]; 0 draws LIBERO's
    /// exact meshes, the default everywhere policies see images): the speed–fidelity trade that
    /// `bench --mesh-error` and `render --mesh-error` measure.
    pub mesh_error_m: f32,
    /// Every frame drawn whole, with no static layer ([`crate::observe::layers`]): what
    /// `bench --whole-frames` compares against.
    pub whole_frames: bool,
}

/// One GL context and scene for an environment's model; cameras are switched per render.
pub struct Renderer {
    // Fields drop in order, and MuJoCo's GL objects must go before the context holding them
    // (`Drop` makes that context current first).
    scene: MjvScene<Arc<MjModel>>,
    context: MjrContext,
    layers: Option<Layers>,
    gl: GlContext,
    option: MjvOption,
    rgb: Vec<u8>,
    size: usize,
    /// LIBERO-Plus's sensor noise on agentview images, for the episode it is set for.
    agentview_noise: Option<NoiseStream>,
}

/// Room in the scene for MuJoCo's own decor geoms beside the model's (mujoco-rs' default).
const EXTRA_GEOMS: usize = 100;

impl Renderer {
    /// `size` must not exceed the offscreen size the scene was compiled with.
    pub fn new(env: &Env, size: usize) -> Result<Self, CameraError> {
        Self::with(env, size, Drawing::default())
    }

    pub fn with(env: &Env, size: usize, drawing: Drawing) -> Result<Self, CameraError> {
        let max = env.model().vis().global.offwidth as usize;
        if size == 0 || size > max {
            return Err(CameraError::Size(size, max));
        }
        let gl = GlContext::new(size)?;
        let lod = RenderLod::build(env.model().ffi(), drawing.mesh_error_m);
        // SAFETY: the Env's own model copy, which nothing else reads while the meshes upload.
        let mut context = unsafe { lod.with_simplified(env.model_ptr(), || MjrContext::new(env.model())) };
        context.offscreen();
        let scene = MjvScene::new(env.model().clone(), env.model().ffi().ngeom as usize + EXTRA_GEOMS);
        let mut option = MjvOption::default();
        // robosuite renders visual geoms only (group 1); collision geoms (group 0) stay hidden.
        option.geomgroup[0] = 0;
        let layers = (!drawing.whole_frames).then(|| Layers::new(env.model()));
        Ok(Renderer { scene, context, layers, gl, option, rgb: vec![0; size * size * 3], size, agentview_noise: None })
    }

    pub fn size(&self) -> usize {
        self.size
    }

    /// How often the static layer of `name` has been drawn (0 for a camera drawn whole).
    pub fn layer_draws(&self, env: &Env, name: &str) -> usize {
        let id = mujoco_camera(env, name).unwrap_or(usize::MAX);
        self.layers.as_ref().map_or(0, |l| l.draws(id))
    }

    /// Corrupts the agentview images rendered from now on (an episode's sensor-noise variation;
    /// `None` for clean images).
    pub fn set_agentview_noise(&mut self, noise: Option<EpisodeNoise>) {
        self.agentview_noise = noise.map(EpisodeNoise::stream);
    }

    /// Renders `name` from the environment's current kinematics, upright.
    pub fn render(&mut self, env: &mut Env, name: &str) -> Result<RgbImage, CameraError> {
        let view = self.update(env, name)?;
        self.draw_scene(view)
    }

    /// What `name` sees now, kept to be drawn later by [`Renderer::draw`]: the image drawn then
    /// is, to the bit, the one [`Renderer::render`] gives now, whatever the environment did in
    /// between (images drawn only when a script reads them, `python/`).
    pub fn capture(&mut self, env: &mut Env, name: &str) -> Result<Capture, CameraError> {
        let view = self.update(env, name)?;
        let scn = self.scene.ffi();
        if scn.nskin > 0 || scn.nflex > 0 {
            return Err(CameraError::Skins);
        }
        // SAFETY: the scene's first `ngeom` geoms, as mjv_updateScene and the culling left them.
        let geoms = unsafe { std::slice::from_raw_parts(scn.geoms, scn.ngeom as usize) }.to_vec();
        Ok(Capture { view, geoms, lights: scn.lights[..scn.nlight as usize].to_vec(), camera: scn.camera.clone() })
    }

    /// Draws a [`Capture`] of this renderer's model.
    pub fn draw(&mut self, capture: &Capture) -> Result<RgbImage, CameraError> {
        self.gl.make_current()?;
        // SAFETY: the scene's own fields, written as mjv_updateScene writes them.
        let scn = unsafe { self.scene.ffi_mut() };
        if capture.geoms.len() > scn.maxgeom as usize {
            return Err(CameraError::Capture(capture.geoms.len(), scn.maxgeom as usize));
        }
        // SAFETY: room for `maxgeom` geoms, checked above.
        unsafe { std::ptr::copy_nonoverlapping(capture.geoms.as_ptr(), scn.geoms, capture.geoms.len()) };
        scn.ngeom = capture.geoms.len() as i32;
        scn.lights[..capture.lights.len()].clone_from_slice(&capture.lights);
        scn.nlight = capture.lights.len() as i32;
        scn.camera = capture.camera.clone();
        self.draw_scene(capture.view)
    }

    /// MuJoCo's abstract scene updated for camera `name` from the environment, culled.
    fn update(&mut self, env: &mut Env, name: &str) -> Result<ViewOf, CameraError> {
        let id = mujoco_camera(env, name)?;
        self.gl.make_current()?;
        let mut camera = MjvCamera::new_fixed(id as u32);
        self.scene.update(env.data_mut(), &self.option, &MjvPerturb::default(), &mut camera);
        // SAFETY: the scene's own geoms, rearranged in place.
        unsafe { cull::cull(self.scene.ffi_mut(), 1.0) };
        // A camera on a body that moves (the wrist's) sees no static part twice alike.
        let model = env.model();
        let in_world = model.cam_mode()[id] == MjtCamLight::mjCAMLIGHT_FIXED
            && model.body_weldid()[model.cam_bodyid()[id] as usize] == 0;
        Ok(ViewOf { camera: id, in_world, agentview: name == View::Agentview.name() })
    }

    /// Draws the scene as `update` (or `draw`) left it and reads it back, upright.
    fn draw_scene(&mut self, view: ViewOf) -> Result<RgbImage, CameraError> {
        self.gl.make_current()?;
        let viewport = MjrRectangle::new(0, 0, self.size as i32, self.size as i32);
        // SAFETY: this renderer's context was made current above; the scene is of its model.
        let layered = view.in_world
            && self
                .layers
                .as_mut()
                .is_some_and(|l| unsafe { l.render(view.camera, viewport, self.scene.ffi_mut(), self.context.ffi()) });
        if !layered {
            self.scene.render(&viewport, &self.context);
        }
        self.context.read_pixels(Some(&mut self.rgb), None, &viewport);
        // LIBERO-Plus corrupts the image as robosuite returns it, in OpenGL's row order.
        let noisy = match &mut self.agentview_noise {
            Some(noise) if view.agentview => {
                Some(noise.apply(&RgbImage { width: self.size, height: self.size, data: self.rgb.clone() }).data)
            }
            _ => None,
        };
        let raw = noisy.as_deref().unwrap_or(&self.rgb);
        Ok(RgbImage::from_bottom_up(self.size, self.size, raw))
    }
}

/// Which camera a scene was updated for, and how it may be drawn.
#[derive(Debug, Clone, Copy)]
struct ViewOf {
    camera: usize,
    /// Fixed in the world: its static part may come from a layer.
    in_world: bool,
    /// LIBERO-Plus's sensor noise applies to agentview only.
    agentview: bool,
}

/// One camera's view of one moment ([`Renderer::capture`]): MuJoCo's abstract scene (the geoms
/// in view, the lights, the GL camera) as `mjv_updateScene` and the culling left it, which is all
/// `mjr_render` reads besides the GPU-side model. The scene has no skins or flexes to keep:
/// LIBERO's models have neither.
#[derive(Clone)]
pub struct Capture {
    view: ViewOf,
    geoms: Vec<MjvGeom>,
    lights: Vec<MjvLight>,
    camera: [MjvGLCamera; 2],
}

impl Drop for Renderer {
    /// MuJoCo frees its GL objects (`mjr_freeContext`) in whatever context is current; one of
    /// another renderer of the thread would lose its framebuffers and textures and draw black
    /// (`env = make(...)` in a Python loop did this). So this renderer's context is made
    /// current first.
    fn drop(&mut self) {
        if self.gl.make_current().is_ok()
            && let Some(l) = &mut self.layers
        {
            // SAFETY: their context is current.
            unsafe { l.free() };
        }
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
    use crate::sim::{DUMMY_ACTION, fixture};

    #[test]
    fn a_capture_drawn_later_is_the_frame_rendered_when_it_was_taken() {
        let mut env = fixture::env(0.0);
        let mut renderer = Renderer::new(&env, 32).unwrap();
        let mut action = DUMMY_ACTION.to_vec();
        action[0] = 0.8;
        action[2] = -0.8;
        let (mut captures, mut rendered) = (Vec::new(), Vec::new());
        for _ in 0..4 {
            env.step(&action, |_| {}).unwrap();
            for camera in ["agentview", "wrist"] {
                rendered.push(renderer.render(&mut env, camera).unwrap());
                captures.push(renderer.capture(&mut env, camera).unwrap());
            }
        }
        assert_ne!(rendered[0], rendered[6], "the arm moved between the first and the last frame");
        // Drawn after the episode moved on, last first.
        for (i, (capture, image)) in captures.iter().zip(&rendered).enumerate().rev() {
            assert_eq!(&renderer.draw(capture).unwrap(), image, "frame {i}");
        }
    }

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
