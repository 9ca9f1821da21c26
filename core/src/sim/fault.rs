//! Faults injected on purpose, to show that `verify` catches the drift they cause: the texture
//! colour-space fix left out, or the controller's gain changed. Only the `verify` command sets
//! one, from `LIBERO_INTEGRAL_VERIFY_FAULT` (`texture-colorspace` or `controller-gain`,
//! documented in docs/src/verify.md for its test). Nothing else reads or sets them, and without
//! one nothing changes.

use std::sync::atomic::{AtomicU8, Ordering};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// Textures uploaded in the colour space their PNGs declare, as MuJoCo ≥ 3.3.3 does by
    /// default (LIBERO's floors then draw about 30% darker).
    TextureColorSpace,
    /// The OSC_POSE stiffness 1.5 times robosuite's (kp 225 instead of 150).
    ControllerGain,
}

impl Fault {
    pub fn parse(text: &str) -> Result<Fault, String> {
        match text {
            "texture-colorspace" => Ok(Fault::TextureColorSpace),
            "controller-gain" => Ok(Fault::ControllerGain),
            other => Err(format!("unknown fault '{other}' (texture-colorspace or controller-gain)")),
        }
    }
}

static ACTIVE: AtomicU8 = AtomicU8::new(0);

/// Turns `fault` on for the rest of the process.
pub fn inject(fault: Fault) {
    ACTIVE.store(fault as u8 + 1, Ordering::Relaxed);
}

pub fn active(fault: Fault) -> bool {
    ACTIVE.load(Ordering::Relaxed) == fault as u8 + 1
}
