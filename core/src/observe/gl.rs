//! Headless OpenGL through EGL, on a chosen EGL device: Mesa's llvmpipe on machines without a
//! GPU, or one of several GPUs.
//!
//! Which device a thread renders on: `LIBERO_INTEGRAL_GPUS=0,1,...` gives worker `w` of the
//! worker pool the device `list[w % len]`; otherwise `MUJOCO_EGL_DEVICE_ID=N` (the variable
//! MuJoCo's Python bindings, dm_control and robosuite set) puts every worker on device `N`;
//! otherwise the first device that makes a context. Indices are EGL's order
//! (`eglQueryDevicesEXT`, as `libero-integral gpus` lists them), which need not be CUDA's or
//! `nvidia-smi`'s.

use std::cell::Cell;
use std::ffi::CString;
use std::num::NonZero;
use std::sync::Once;

use glutin::api::egl::context::PossiblyCurrentContext;
use glutin::api::egl::device::Device;
use glutin::api::egl::display::Display;
use glutin::api::egl::surface::Surface;
use glutin::config::{ConfigSurfaceTypes, ConfigTemplateBuilder};
use glutin::context::{ContextApi, ContextAttributesBuilder, GlProfile, Version};
use glutin::prelude::{GlDisplay, NotCurrentGlContext, PossiblyCurrentGlContext};
use glutin::surface::{PbufferSurface, SurfaceAttributesBuilder};

/// The variable naming each worker's EGL device.
pub const GPUS_VAR: &str = "LIBERO_INTEGRAL_GPUS";
/// MuJoCo's variable for one EGL device for all.
pub const MUJOCO_VAR: &str = "MUJOCO_EGL_DEVICE_ID";

thread_local! {
    /// The worker-pool index of this thread, set by [`crate::run::pool`].
    static WORKER: Cell<usize> = const { Cell::new(0) };
}

/// Marks this thread as worker `w` of the pool, for [`GPUS_VAR`].
pub fn set_worker(w: usize) {
    WORKER.set(w);
}

/// The EGL device worker `worker` renders on, from the two variables' values (`None`: the first
/// that works).
pub fn device_for(worker: usize, gpus: Option<&str>, mujoco: Option<&str>) -> Result<Option<usize>, String> {
    let parse =
        |var: &str, s: &str| s.trim().parse::<usize>().map_err(|_| format!("{var}: '{s}' is not an EGL device index"));
    if let Some(list) = gpus.filter(|s| !s.trim().is_empty()) {
        let devices: Vec<usize> = list.split(',').map(|s| parse(GPUS_VAR, s)).collect::<Result<_, _>>()?;
        return Ok(Some(devices[worker % devices.len()]));
    }
    mujoco.filter(|s| !s.trim().is_empty()).map(|s| parse(MUJOCO_VAR, s)).transpose()
}

#[derive(Debug, thiserror::Error)]
pub enum GlError {
    /// The device asked for is not there, or a variable does not parse.
    #[error("{0}")]
    Device(String),
    #[error("cannot start headless OpenGL (EGL): {0}; install libegl1 libegl-mesa0 libgl1-mesa-dri")]
    Egl(String),
}

/// One EGL device as `gpus` lists it.
pub struct DeviceInfo {
    pub index: usize,
    pub name: String,
    pub software: bool,
}

/// The EGL devices of this machine, in EGL's order.
pub fn devices() -> Result<Vec<DeviceInfo>, String> {
    let all = Device::query_devices().map_err(|e| e.to_string())?;
    Ok(all
        .enumerate()
        .map(|(index, d)| DeviceInfo {
            index,
            name: Some(
                [d.vendor(), d.name(), d.drm_render_device_node_path().and_then(|p| p.to_str())]
                    .into_iter()
                    .flatten()
                    .collect::<Vec<_>>()
                    .join(" "),
            )
            .filter(|n| !n.is_empty())
            .unwrap_or_else(|| "(unnamed)".into()),
            software: d.extensions().contains("EGL_MESA_device_software"),
        })
        .collect())
}

/// A GL context with a pbuffer surface, as mujoco-rs' `GlStateEgl` makes it (depth 24,
/// stencil 8, compatibility profile: MuJoCo draws with fixed-function OpenGL).
pub struct GlContext {
    context: PossiblyCurrentContext,
    surface: Surface<PbufferSurface>,
}

static FALLBACK_NOTICE: Once = Once::new();

impl GlContext {
    /// A context for `size`² images on this thread's device, made current.
    pub fn new(size: usize) -> Result<GlContext, GlError> {
        let worker = WORKER.get();
        let chosen =
            device_for(worker, std::env::var(GPUS_VAR).ok().as_deref(), std::env::var(MUJOCO_VAR).ok().as_deref())
                .map_err(GlError::Device)?;
        let devices: Vec<Device> = Device::query_devices().map_err(|e| GlError::Egl(e.to_string()))?.collect();
        if devices.is_empty() {
            return Err(GlError::Egl("EGL lists no device".into()));
        }
        if let Some(i) = chosen {
            let d = devices.get(i).ok_or_else(|| GlError::Device(format!("EGL device {i} asked for (worker {worker}), but EGL lists {} (0..={}); `libero-integral gpus` lists them", devices.len(), devices.len() - 1)))?;
            return Self::on(d, size).map_err(|e| GlError::Egl(format!("EGL device {i}: {e}")));
        }
        let mut failures = Vec::new();
        for (i, d) in devices.iter().enumerate() {
            match Self::on(d, size) {
                Ok(c) => {
                    if !failures.is_empty() {
                        FALLBACK_NOTICE.call_once(|| {
                            eprintln!("note: {}; rendering on EGL device {i} instead", failures.join("; "))
                        });
                    }
                    return Ok(c);
                }
                Err(e) => failures.push(format!("EGL device {i} is not usable ({e})")),
            }
        }
        Err(GlError::Egl(failures.join("; ")))
    }

    fn on(device: &Device, size: usize) -> Result<GlContext, glutin::error::Error> {
        let side = NonZero::new(size as u32).expect("size checked by the renderer");
        // SAFETY: the device comes from EGL's own list; no native display is shared.
        let display = unsafe { Display::with_device(device, None)? };
        let template = ConfigTemplateBuilder::new()
            .with_surface_type(ConfigSurfaceTypes::PBUFFER)
            .with_alpha_size(0)
            .with_depth_size(24)
            .with_stencil_size(8)
            .build();
        // SAFETY: configs of the display just made.
        let config = unsafe { display.find_configs(template)? }
            .next()
            .ok_or(glutin::error::ErrorKind::NotSupported("no pbuffer config with depth and stencil"))?;
        let attrs = ContextAttributesBuilder::new()
            .with_profile(GlProfile::Compatibility)
            .with_context_api(ContextApi::OpenGl(Some(Version::new(2, 0))))
            .build(None);
        // SAFETY: the config belongs to the display.
        let context = unsafe { display.create_context(&config, &attrs)? };
        let surface = unsafe {
            display
                .create_pbuffer_surface(&config, &SurfaceAttributesBuilder::<PbufferSurface>::new().build(side, side))?
        };
        let context = context.make_current(&surface)?;
        // OpenGL entry points, for the static layer's own drawing (`observe::layers`). With
        // libglvnd they dispatch on the current context, so one table serves every context.
        static LOADED: Once = Once::new();
        LOADED.call_once(|| {
            gl::load_with(|name| CString::new(name).map_or(std::ptr::null(), |n| display.get_proc_address(&n)))
        });
        Ok(GlContext { context, surface })
    }

    pub fn make_current(&self) -> Result<(), GlError> {
        self.context.make_current(&self.surface).map_err(|e| GlError::Egl(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn workers_take_the_listed_devices_in_turn() {
        let d = |w, g, m| device_for(w, g, m).unwrap();
        assert_eq!(d(0, None, None), None);
        assert_eq!(d(3, None, Some("2")), Some(2));
        assert_eq!(d(0, Some("1,3"), Some("2")), Some(1));
        assert_eq!(d(1, Some("1,3"), None), Some(3));
        assert_eq!(d(2, Some("1, 3"), None), Some(1));
        assert_eq!(d(5, Some(" "), None), None);
        assert!(device_for(0, Some("0,gpu1"), None).unwrap_err().contains("'gpu1'"));
        assert!(device_for(0, None, Some("-1")).unwrap_err().contains(MUJOCO_VAR));
    }
}
