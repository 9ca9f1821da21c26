//! The image operations LIBERO-Plus's noise is made of, each as the Python library it calls
//! computes it (see the parent module): blurs on float planes, SciPy's linear zoom, NumPy's
//! diamond-square fractal.

use libero_interface::RgbImage;

use super::Draws;

/// An image as floats, `[row][col][channel]`.
#[derive(Clone)]
pub(super) struct Planes {
    pub(super) h: usize,
    pub(super) w: usize,
    pub(super) v: Vec<f64>,
}

impl Planes {
    /// NumPy's `np.array(img) / 255.`.
    pub(super) fn from(img: &RgbImage) -> Planes {
        Planes { h: img.height, w: img.width, v: img.data.iter().map(|&b| b as f64 / 255.0).collect() }
    }
    pub(super) fn at(&self, r: usize, c: usize, ch: usize) -> f64 {
        self.v[(r * self.w + c) * 3 + ch]
    }
    /// NumPy's `np.clip(x, 0, 1) * 255` then `.astype(np.uint8)` (truncation).
    pub(super) fn to_image(&self) -> RgbImage {
        let data = self.v.iter().map(|&x| (x.clamp(0.0, 1.0) * 255.0) as u8).collect();
        RgbImage { width: self.w, height: self.h, data }
    }
}

/// SciPy's `gaussian_filter(x, (sigma, sigma, 0), mode='nearest', truncate=4.0)`.
pub(super) fn gaussian(p: &Planes, sigma: f64) -> Planes {
    let radius = (4.0 * sigma + 0.5) as i64;
    let mut weights: Vec<f64> = (-radius..=radius).map(|i| (-0.5 * (i * i) as f64 / (sigma * sigma)).exp()).collect();
    let total: f64 = weights.iter().sum();
    weights.iter_mut().for_each(|w| *w /= total);
    let pass = |src: &Planes, along_rows: bool| {
        let mut out = src.clone();
        for r in 0..src.h {
            for c in 0..src.w {
                for ch in 0..3 {
                    let mut acc = 0.0;
                    for (k, w) in (-radius..=radius).zip(&weights) {
                        let (rr, cc) = if along_rows {
                            ((r as i64 + k).clamp(0, src.h as i64 - 1) as usize, c)
                        } else {
                            (r, (c as i64 + k).clamp(0, src.w as i64 - 1) as usize)
                        };
                        acc += w * src.at(rr, cc, ch);
                    }
                    out.v[(r * src.w + c) * 3 + ch] = acc;
                }
            }
        }
        out
    };
    pass(&pass(p, true), false)
}

/// ImageMagick 6's `MotionBlurImage(radius, sigma, angle)` on an 8-bit image, Q16 arithmetic:
/// a one-sided Gaussian trail of `2·ceil(radius)+1` taps along `angle`, edge pixels repeated.
pub(super) fn motion_blur(img: &RgbImage, radius: f64, sigma: f64, angle: f64) -> RgbImage {
    let width = (2.0 * radius.ceil() + 1.0) as usize;
    let mut kernel: Vec<f64> = (0..width)
        .map(|i| (-((i * i) as f64) / (2.0 * sigma * sigma)).exp() / ((2.0 * std::f64::consts::PI).sqrt() * sigma))
        .collect();
    let total: f64 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= total);
    let (sin, cos) = angle.to_radians().sin_cos();
    let (px, py) = (width as f64 * sin, width as f64 * cos);
    let norm = px.hypot(py);
    let offsets: Vec<(i64, i64)> = (0..width)
        .map(|i| (((i as f64 * py) / norm - 0.5).ceil() as i64, ((i as f64 * px) / norm - 0.5).ceil() as i64))
        .collect();
    let (h, w) = (img.height as i64, img.width as i64);
    let mut data = Vec::with_capacity(img.data.len());
    for y in 0..h {
        for x in 0..w {
            for ch in 0..3 {
                let mut q = 0.0;
                for (k, (dx, dy)) in kernel.iter().zip(&offsets) {
                    let (xx, yy) = ((x + dx).clamp(0, w - 1), (y + dy).clamp(0, h - 1));
                    q += k * img.data[((yy * w + xx) * 3) as usize + ch] as f64 * 257.0;
                }
                // ClampToQuantum (round to Q16), then ScaleQuantumToChar when written as 8-bit PNG.
                let q = (q + 0.5).clamp(0.0, 65535.0) as u32;
                data.push((((q + 128) - ((q + 128) >> 8)) >> 8) as u8);
            }
        }
    }
    RgbImage { width: img.width, height: img.height, data }
}

/// `np.arange(start, stop, step)`'s values: NumPy steps by `(start + step) − start`.
pub(super) fn arange(start: f64, stop: f64, step: f64) -> Vec<f64> {
    let n = ((stop - start) / step).ceil() as usize;
    let delta = (start + step) - start;
    (0..n).map(|i| start + i as f64 * delta).collect()
}

/// Python's `round`: halves to even.
pub(super) fn round_half_even(v: f64) -> usize {
    let r = v.round();
    (if (v - v.trunc()).abs() == 0.5 && r % 2.0 != 0.0 { r - v.signum() } else { r }) as usize
}

/// LIBERO-Plus's `clipped_zoom` in float32 on an `n`×`n` image: the centre `ceil(n/z)` square
/// scaled by `scipy.ndimage.zoom(order=1)` and trimmed back to `n`.
pub(super) fn clipped_zoom(p: &[f32], n: usize, z: f64) -> Vec<f32> {
    let ch = (n as f64 / z).ceil() as usize;
    let top = (n - ch) / 2;
    let out = round_half_even(ch as f64 * z);
    let trim = (out - n) / 2;
    // zoom's grid: output index i samples input i · (ch − 1) / (out − 1), linearly.
    let scale = (ch - 1) as f64 / (out - 1) as f64;
    let taps: Vec<(usize, usize, f64)> = (trim..trim + n)
        .map(|i| {
            let s = i as f64 * scale;
            let i0 = (s.floor() as usize).min(ch - 1);
            (i0, (i0 + 1).min(ch - 1), s - i0 as f64)
        })
        .collect();
    let mut result = vec![0f32; n * n * 3];
    for (r, &(r0, r1, fr)) in taps.iter().enumerate() {
        for (c, &(c0, c1, fc)) in taps.iter().enumerate() {
            for k in 0..3 {
                let v = |rr: usize, cc: usize| p[((top + rr) * n + top + cc) * 3 + k] as f64;
                let upper = v(r0, c0) * (1.0 - fc) + v(r0, c1) * fc;
                let lower = v(r1, c0) * (1.0 - fc) + v(r1, c1) * fc;
                result[(r * n + c) * 3 + k] = (upper * (1.0 - fr) + lower * fr) as f32;
            }
        }
    }
    result
}

/// LIBERO-Plus's `plasma_fractal(mapsize, wibbledecay)`: diamond-square, normalised to [0, 1].
pub(super) fn plasma_fractal(size: usize, decay: f64, draws: &mut dyn Draws) -> Vec<f64> {
    let mut map = vec![0.0f64; size * size];
    let mut step = size;
    let mut wibble = 100.0;
    let idx = |r: usize, c: usize| r * size + c;
    while step >= 2 {
        let half = step / 2;
        let n = size / step;
        // fillsquares: each square's centre is the mean of its corners (wrapping) plus wibble.
        for i in 0..n {
            for j in 0..n {
                let (r, c, r1, c1) = (i * step, j * step, ((i + 1) % n) * step, ((j + 1) % n) * step);
                let sum = map[idx(r, c)] + map[idx(r1, c)] + map[idx(r, c1)] + map[idx(r1, c1)];
                map[idx(r + half, c + half)] = sum / 4.0 + wibble * draws.uniform(-wibble, wibble);
            }
        }
        // filldiamonds: the two edge midpoints of each square, first the top edges, then the left.
        let dr = |map: &Vec<f64>, i: usize, j: usize| map[idx(i * step + half, j * step + half)];
        let ul = |map: &Vec<f64>, i: usize, j: usize| map[idx(i * step, j * step)];
        let mut top = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                top[i * n + j] =
                    dr(&map, i, j) + dr(&map, (i + n - 1) % n, j) + ul(&map, i, j) + ul(&map, i, (j + 1) % n);
            }
        }
        for i in 0..n {
            for j in 0..n {
                map[idx(i * step, j * step + half)] = top[i * n + j] / 4.0 + wibble * draws.uniform(-wibble, wibble);
            }
        }
        let mut left = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                left[i * n + j] =
                    dr(&map, i, j) + dr(&map, i, (j + n - 1) % n) + ul(&map, i, j) + ul(&map, (i + 1) % n, j);
            }
        }
        for i in 0..n {
            for j in 0..n {
                map[idx(i * step + half, j * step)] = left[i * n + j] / 4.0 + wibble * draws.uniform(-wibble, wibble);
            }
        }
        step /= 2;
        wibble /= decay;
    }
    let min = map.iter().cloned().fold(f64::INFINITY, f64::min);
    map.iter_mut().for_each(|v| *v -= min);
    let max = map.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    map.iter_mut().for_each(|v| *v /= max);
    map
}
