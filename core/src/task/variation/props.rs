//! LIBERO-PRO 2.0's parts of a scene: its generated perturbation assets as props (one box
//! each), and the checks of the scene variations that add, scale or swap in geometry.

use serde::{Deserialize, Serialize};

use super::SceneVariation;

/// A box welded to the world, 5 m below the floor until placed: LIBERO-PRO 2.0's generated
/// perturbation assets are one box each (occlusion screen, barrier panel, support riser).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prop {
    /// The body's name (`perturbation_s12_0`, as its runtime names what it injects).
    pub name: String,
    pub half_size: [f64; 3],
    /// The box's centre above the body's origin (its bottom sits on the origin).
    pub lift: f64,
    pub rgba: [f64; 4],
    /// Whether it collides (its runtime turns collisions off for the occlusion screen).
    #[serde(default = "yes")]
    pub collides: bool,
}

fn yes() -> bool {
    true
}

/// Why a props, scale or asset variation cannot be built, if it cannot: the variation's name
/// and what is wrong.
pub(super) fn invalid(v: &SceneVariation) -> Option<(&'static str, String)> {
    let positive = |f: f64| f.is_finite() && f > 0.0;
    match v {
        SceneVariation::Scale { factors, .. } if !factors.iter().all(|f| positive(*f)) => {
            Some(("scale", format!("factors {factors:?} must be finite and above 0")))
        }
        SceneVariation::Asset { scale, .. } if !positive(*scale) => {
            Some(("asset", format!("scale {scale} must be finite and above 0")))
        }
        SceneVariation::Props { props } => props.iter().find_map(Prop::invalid).map(|m| ("props", m)),
        _ => None,
    }
}

impl Prop {
    /// Why the prop cannot be built, if it cannot: a size that is not positive, a number that is
    /// not finite, a colour outside 0–1.
    fn invalid(&self) -> Option<String> {
        let sized = self.half_size.iter().all(|h| h.is_finite() && *h > 0.0) && self.lift.is_finite();
        let coloured = self.rgba.iter().all(|c| (0.0..=1.0).contains(c));
        (!(sized && coloured)).then(|| {
            format!(
                "prop '{}': half_size {:?} must be above 0, lift {} finite, rgba {:?} within 0..=1",
                self.name, self.half_size, self.lift, self.rgba
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_prop_or_a_scale_that_cannot_be_built_is_named() {
        let prop =
            Prop { name: "screen".into(), half_size: [0.06, 0.0, 0.08], lift: 0.08, rgba: [0.3; 4], collides: true };
        let (variation, message) = invalid(&SceneVariation::Props { props: vec![prop] }).unwrap();
        assert!(variation == "props" && message.contains("screen"), "{message}");
        let scale = SceneVariation::Scale {
            object: crate::task::goal::Role::Object,
            factors: [1.0, f64::NAN, 1.0],
            sites: false,
        };
        assert_eq!(invalid(&scale).map(|v| v.0), Some("scale"));
    }
}
