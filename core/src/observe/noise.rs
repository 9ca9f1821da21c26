//! Sensor noise on rendered images, LIBERO-Plus's five corruptions at severities 1 to 5:
//! motion blur, Gaussian blur, zoom blur, fog and glass blur. LIBERO-Plus applies them with
//! ImageMagick to the agentview image only; these are the same operations written directly, with
//! parameters that grow with severity, not a pixel-exact copy of ImageMagick's.

use libero_interface::RgbImage;

pub use crate::task::variation::{NoiseKind, SensorNoise};

fn px(img: &RgbImage, x: i64, y: i64) -> [f32; 3] {
    let x = x.clamp(0, img.width as i64 - 1) as usize;
    let y = y.clamp(0, img.height as i64 - 1) as usize;
    let i = 3 * (y * img.width + x);
    [img.data[i] as f32, img.data[i + 1] as f32, img.data[i + 2] as f32]
}

fn build(img: &RgbImage, mut f: impl FnMut(usize, usize) -> [f32; 3]) -> RgbImage {
    let mut data = Vec::with_capacity(img.data.len());
    for y in 0..img.height {
        for x in 0..img.width {
            data.extend(f(x, y).map(|v| v.round().clamp(0.0, 255.0) as u8));
        }
    }
    RgbImage { width: img.width, height: img.height, data }
}

fn average(samples: impl Iterator<Item = [f32; 3]>) -> [f32; 3] {
    let (mut acc, mut n) = ([0.0f32; 3], 0.0f32);
    for s in samples {
        for c in 0..3 {
            acc[c] += s[c];
        }
        n += 1.0;
    }
    acc.map(|v| v / n)
}

fn gaussian(img: &RgbImage, sigma: f32) -> RgbImage {
    let r = (3.0 * sigma).ceil() as i64;
    let w: Vec<f32> = (-r..=r).map(|d| (-(d * d) as f32 / (2.0 * sigma * sigma)).exp()).collect();
    let total: f32 = w.iter().sum();
    let pass = |img: &RgbImage, dx: i64, dy: i64| {
        build(img, |x, y| {
            let mut acc = [0.0f32; 3];
            for (k, wk) in (-r..=r).zip(&w) {
                let p = px(img, x as i64 + k * dx, y as i64 + k * dy);
                for c in 0..3 {
                    acc[c] += p[c] * wk / total;
                }
            }
            acc
        })
    };
    pass(&pass(img, 1, 0), 0, 1)
}

impl SensorNoise {
    pub fn apply(&self, img: &RgbImage) -> RgbImage {
        let s = self.severity.clamp(1, 5) as f32;
        let scale = (img.width as f32 / 256.0).max(0.5);
        match self.kind {
            NoiseKind::MotionBlur => {
                let len = (3.0 * s * scale).ceil() as i64;
                build(img, |x, y| average((-len..=len).map(|d| px(img, x as i64 + d, y as i64))))
            }
            NoiseKind::GaussianBlur => gaussian(img, 0.8 * s * scale),
            NoiseKind::ZoomBlur => {
                let (cx, cy) = (img.width as f32 / 2.0, img.height as f32 / 2.0);
                let steps = 6;
                build(img, |x, y| {
                    average((0..=steps).map(|k| {
                        let z = 1.0 - 0.03 * s * k as f32 / steps as f32;
                        px(img, (cx + (x as f32 - cx) * z) as i64, (cy + (y as f32 - cy) * z) as i64)
                    }))
                })
            }
            NoiseKind::Fog => {
                // A grey haze, denser towards the top of the image, as distance grows there.
                let density = 0.12 * s;
                build(img, |x, y| {
                    let a = (density * (1.2 - y as f32 / img.height as f32)).clamp(0.0, 0.9);
                    px(img, x as i64, y as i64).map(|v| v * (1.0 - a) + 200.0 * a)
                })
            }
            NoiseKind::GlassBlur => {
                // Each pixel takes a neighbour's colour, chosen by a fixed hash so the result is
                // the same on every run, then a light blur.
                let reach = (s * scale).ceil() as i64;
                let jittered = build(img, |x, y| {
                    let h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
                    let h = h ^ (h >> 29);
                    let span = (2 * reach + 1) as u64;
                    let (dx, dy) = ((h % span) as i64 - reach, ((h / span) % span) as i64 - reach);
                    px(img, x as i64 + dx, y as i64 + dy)
                });
                gaussian(&jittered, 0.6 * scale.max(0.5))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker(n: usize) -> RgbImage {
        let mut data = Vec::new();
        for y in 0..n {
            for x in 0..n {
                let v = if (x / 4 + y / 4) % 2 == 0 { 255 } else { 0 };
                data.extend([v, v / 2, 255 - v]);
            }
        }
        RgbImage { width: n, height: n, data }
    }

    fn mad(a: &RgbImage, b: &RgbImage) -> f64 {
        a.data.iter().zip(&b.data).map(|(x, y)| (*x as f64 - *y as f64).abs()).sum::<f64>() / a.data.len() as f64
    }

    #[test]
    fn every_kind_changes_the_image_more_at_higher_severity() {
        let img = checker(64);
        for kind in [NoiseKind::MotionBlur, NoiseKind::GaussianBlur, NoiseKind::ZoomBlur, NoiseKind::Fog, NoiseKind::GlassBlur] {
            let weak = SensorNoise { kind, severity: 1 }.apply(&img);
            let strong = SensorNoise { kind, severity: 5 }.apply(&img);
            assert_eq!((weak.width, weak.height, weak.data.len()), (64, 64, img.data.len()));
            let (dw, ds) = (mad(&img, &weak), mad(&img, &strong));
            assert!(dw > 1.0 && ds > dw, "{kind:?}: severity 1 changes {dw:.1}, severity 5 {ds:.1}");
            assert_eq!(SensorNoise { kind, severity: 3 }.apply(&img), SensorNoise { kind, severity: 3 }.apply(&img), "{kind:?} is deterministic");
        }
    }
}
