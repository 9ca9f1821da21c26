//! What observation effects do to an image's bytes, as NumPy does it in LIBERO-PRO 2.0's
//! `transform_observation`.

use libero_interface::RgbImage;
use rand::Rng;

/// A standard normal draw (Box–Muller).
pub(super) fn normal(rng: &mut impl Rng) -> f64 {
    let u: f64 = 1.0 - rng.r#gen::<f64>();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * rng.r#gen::<f64>()).cos()
}

/// Values scaled by `gain`, truncated to bytes (`astype(uint8)`).
pub(super) fn expose(image: &mut RgbImage, gain: f32) {
    image.data.iter_mut().for_each(|v| *v = (*v as f32 * gain) as u8);
}

/// Values scaled by `gain` plus N(0, sigma²) noise, clipped to bytes.
pub(super) fn degrade(image: &mut RgbImage, gain: f64, sigma: f64, rng: &mut impl Rng) {
    for v in image.data.iter_mut() {
        *v = (f64::from(*v) * gain + sigma * normal(rng)).clamp(0.0, 255.0) as u8;
    }
}

/// `image`'s content moved up and left by `max(1, size / divisor)` pixels, wrapping round.
pub(super) fn shifted(image: &RgbImage, divisor: usize) -> RgbImage {
    let (w, h) = (image.width, image.height);
    let s = (w / divisor).max(1);
    let mut data = vec![0; image.data.len()];
    for r in 0..h {
        for c in 0..w {
            let from = (((r + s) % h) * w + (c + s) % w) * 3;
            data[(r * w + c) * 3..][..3].copy_from_slice(&image.data[from..from + 3]);
        }
    }
    RgbImage { width: w, height: h, data }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shift_moves_content_up_and_left_wrapping_round() {
        // Rows 0..4 of a 4×4 image hold 0, 1, 2, 3 (upright); moved up and left by 4 / 4 = 1.
        let image = RgbImage {
            width: 4,
            height: 4,
            data: (0..16).flat_map(|p| [(p / 4) as u8 * 10 + (p % 4) as u8; 3]).collect(),
        };
        let moved = shifted(&image, 4);
        assert_eq!(moved.data[0], 11, "row 1, column 1 comes to the top left");
        assert_eq!(moved.data[(3 * 4 + 3) * 3], 0, "row 0, column 0 wraps to the bottom right");
    }
}
