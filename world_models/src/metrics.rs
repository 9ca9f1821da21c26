//! How close a world model's predicted frame is to the simulator's: PSNR, and SSIM as
//! scikit-image computes it, `structural_similarity(a, b, gaussian_weights=True,
//! channel_axis=2, data_range=255)` (Wang et al. 2004: an 11×11 Gaussian window of σ 1.5, each
//! RGB channel apart, averaged; sample covariances, scikit-image's default), so that the
//! numbers compare with the papers' scripts; and the Fréchet distance FID and FVD are made of.

use libero_interface::RgbImage;

/// PSNR of identical frames (scikit-image gives infinity), as the TrAct paper's tables write it.
pub const IDENTICAL_DB: f64 = 100.0;

#[derive(Debug, PartialEq, thiserror::Error)]
pub enum MetricError {
    #[error("the frames differ in size: {0}×{1} and {2}×{3}")]
    Size(usize, usize, usize, usize),
    #[error("SSIM's 11×11 window needs frames of at least 11×11, not {0}×{1}")]
    TooSmall(usize, usize),
    #[error("a Fréchet distance needs at least 2 feature vectors of one length on each side, not {0} and {1}")]
    Features(usize, usize),
}

fn same_size(a: &RgbImage, b: &RgbImage) -> Result<(), MetricError> {
    if (a.width, a.height) == (b.width, b.height) && a.data.len() == b.data.len() {
        Ok(())
    } else {
        Err(MetricError::Size(a.width, a.height, b.width, b.height))
    }
}

/// Peak signal-to-noise ratio in dB over all pixels and channels, 255 the peak.
pub fn psnr(a: &RgbImage, b: &RgbImage) -> Result<f64, MetricError> {
    same_size(a, b)?;
    let mse =
        a.data.iter().zip(&b.data).map(|(x, y)| (*x as f64 - *y as f64).powi(2)).sum::<f64>() / a.data.len() as f64;
    Ok(if mse == 0.0 { IDENTICAL_DB } else { 10.0 * (255.0f64 * 255.0 / mse).log10() })
}

/// Window radius: scipy's `int(truncate * sigma + 0.5)` with scikit-image's truncate 3.5.
const RADIUS: usize = 5;
const SIGMA: f64 = 1.5;

/// The normalized 1-D Gaussian of `scipy.ndimage.gaussian_filter`.
fn kernel() -> [f64; 2 * RADIUS + 1] {
    let mut k = std::array::from_fn(|i| (-0.5 * ((i as f64 - RADIUS as f64) / SIGMA).powi(2)).exp());
    let sum: f64 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    k
}

/// The Gaussian-weighted mean of `v` (h × w, row-major) at every pixel at least RADIUS from
/// the border, where the window lies inside the frame (so scipy's border mode never matters:
/// scikit-image crops that margin before averaging).
fn blur(v: &[f64], w: usize, h: usize, k: &[f64]) -> Vec<f64> {
    let n = 2 * RADIUS + 1;
    let mut rows = vec![0.0; w * h];
    for y in 0..h {
        for x in RADIUS..w - RADIUS {
            rows[y * w + x] = (0..n).map(|i| k[i] * v[y * w + x + i - RADIUS]).sum();
        }
    }
    let mut out = vec![0.0; w * h];
    for y in RADIUS..h - RADIUS {
        for x in RADIUS..w - RADIUS {
            out[y * w + x] = (0..n).map(|i| k[i] * rows[(y + i - RADIUS) * w + x]).sum();
        }
    }
    out
}

/// Mean structural similarity over the three channels.
pub fn ssim(a: &RgbImage, b: &RgbImage) -> Result<f64, MetricError> {
    same_size(a, b)?;
    let (w, h) = (a.width, a.height);
    if w < 2 * RADIUS + 1 || h < 2 * RADIUS + 1 {
        return Err(MetricError::TooSmall(w, h));
    }
    let k = kernel();
    let (c1, c2) = ((0.01 * 255.0f64).powi(2), (0.03 * 255.0f64).powi(2));
    let np = ((2 * RADIUS + 1) * (2 * RADIUS + 1)) as f64;
    let cov_norm = np / (np - 1.0);
    let mut total = 0.0;
    for c in 0..3 {
        let x: Vec<f64> = a.data.iter().skip(c).step_by(3).map(|&v| v as f64).collect();
        let y: Vec<f64> = b.data.iter().skip(c).step_by(3).map(|&v| v as f64).collect();
        let product = |p: &[f64], q: &[f64]| p.iter().zip(q).map(|(u, v)| u * v).collect::<Vec<f64>>();
        let (ux, uy) = (blur(&x, w, h, &k), blur(&y, w, h, &k));
        let (uxx, uyy, uxy) =
            (blur(&product(&x, &x), w, h, &k), blur(&product(&y, &y), w, h, &k), blur(&product(&x, &y), w, h, &k));
        let mut sum = 0.0;
        for py in RADIUS..h - RADIUS {
            for px in RADIUS..w - RADIUS {
                let i = py * w + px;
                let (vx, vy, vxy) = (
                    cov_norm * (uxx[i] - ux[i] * ux[i]),
                    cov_norm * (uyy[i] - uy[i] * uy[i]),
                    cov_norm * (uxy[i] - ux[i] * uy[i]),
                );
                sum += ((2.0 * ux[i] * uy[i] + c1) * (2.0 * vxy + c2))
                    / ((ux[i] * ux[i] + uy[i] * uy[i] + c1) * (vx + vy + c2));
            }
        }
        total += sum / ((w - 2 * RADIUS) * (h - 2 * RADIUS)) as f64;
    }
    Ok(total / 3.0)
}

/// The Fréchet distance between Gaussians fitted to two sets of feature vectors (FID over
/// Inception features, FVD over I3D features): |μ₁ − μ₂|² + Tr(Σ₁ + Σ₂ − 2 (Σ₁Σ₂)^½), with
/// sample covariances as `numpy.cov` computes them (pytorch-fid's `calculate_frechet_distance`).
/// Tr((Σ₁Σ₂)^½) is taken as Tr((Σ₁^½ Σ₂ Σ₁^½)^½), the same number from two symmetric
/// eigendecompositions, where SciPy's `sqrtm` of the product can turn complex on round-off.
pub fn frechet_distance(a: &[Vec<f64>], b: &[Vec<f64>]) -> Result<f64, MetricError> {
    let d = a.first().map_or(0, Vec::len);
    if a.len() < 2 || b.len() < 2 || a.iter().chain(b).any(|v| v.len() != d) || d == 0 {
        return Err(MetricError::Features(a.len(), b.len()));
    }
    let (mu_a, cov_a) = gaussian(a, d);
    let (mu_b, cov_b) = gaussian(b, d);
    let root_a = psd_sqrt(&cov_a);
    let m = &root_a * &cov_b * &root_a;
    let trace_root: f64 =
        nalgebra::SymmetricEigen::new((&m + m.transpose()) * 0.5).eigenvalues.iter().map(|l| l.max(0.0).sqrt()).sum();
    Ok((mu_a - mu_b).norm_squared() + cov_a.trace() + cov_b.trace() - 2.0 * trace_root)
}

fn gaussian(x: &[Vec<f64>], d: usize) -> (nalgebra::DVector<f64>, nalgebra::DMatrix<f64>) {
    let n = x.len();
    let m = nalgebra::DMatrix::from_fn(n, d, |i, j| x[i][j]);
    let mean = m.row_mean().transpose();
    let centred = nalgebra::DMatrix::from_fn(n, d, |i, j| m[(i, j)] - mean[j]);
    (mean, centred.transpose() * &centred / (n - 1) as f64)
}

/// The symmetric square root of a positive semi-definite matrix (negative round-off clipped).
fn psd_sqrt(m: &nalgebra::DMatrix<f64>) -> nalgebra::DMatrix<f64> {
    let e = nalgebra::SymmetricEigen::new(m.clone());
    let roots = nalgebra::DMatrix::from_diagonal(&e.eigenvalues.map(|l| l.max(0.0).sqrt()));
    &e.eigenvectors * roots * e.eigenvectors.transpose()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: usize, h: usize, f: impl Fn(usize, usize, usize, usize) -> u8) -> RgbImage {
        let data = (0..w * h * 3).map(|i| f(i, (i / 3) % w, i / 3 / w, i % 3)).collect();
        RgbImage { width: w, height: h, data }
    }

    /// Reference values from scikit-image 0.26.0 on the same frames (`structural_similarity(a,
    /// b, gaussian_weights=True, channel_axis=2, data_range=255)`, `peak_signal_noise_ratio(a,
    /// b, data_range=255)`), built in NumPy exactly as `image` builds them here.
    #[test]
    fn psnr_and_ssim_are_scikit_images() {
        let a = image(32, 24, |i, _, _, _| ((i * 37 + (i * i) % 251) % 256) as u8);
        let b = image(32, 24, |i, _, _, _| {
            (((i * 37 + (i * i) % 251) % 256) as i64 + ((i * 7919) % 41) as i64 - 20).clamp(0, 255) as u8
        });
        assert!((ssim(&a, &b).unwrap() - 0.9870046452788781).abs() < 1e-6);
        assert!((psnr(&a, &b).unwrap() - 26.832453455059863).abs() < 1e-9);
        let c = image(32, 24, |_, x, y, ch| [(x * 8) % 256, (y * 10) % 256, ((x + y) * 4) % 256][ch] as u8);
        let d =
            image(32, 24, |_, x, y, ch| ([(x * 8) % 256, (y * 10) % 256, ((x + y) * 4) % 256][ch] + 12).min(255) as u8);
        assert!((ssim(&c, &d).unwrap() - 0.9926076852799174).abs() < 1e-6);
        assert!((psnr(&c, &d).unwrap() - 26.57712688884722).abs() < 1e-9);
        assert_eq!(psnr(&a, &a).unwrap(), IDENTICAL_DB);
        assert!((ssim(&a, &a).unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(ssim(&a, &c).map(|_| ()), Ok(()));
        let small = image(10, 24, |_, _, _, _| 0);
        assert_eq!(ssim(&small, &small), Err(MetricError::TooSmall(10, 24)));
        assert_eq!(psnr(&a, &small), Err(MetricError::Size(32, 24, 10, 24)));
    }

    #[test]
    fn the_frechet_distance_of_gaussians_in_closed_form() {
        // One dimension: (μ₁ − μ₂)² + (σ₁ − σ₂)². Samples {0, 2} and {3, 7}: μ 1 and 5, σ² 2 and 8.
        let d = frechet_distance(&[vec![0.0], vec![2.0]], &[vec![3.0], vec![7.0]]).unwrap();
        assert!((d - (16.0 + (2.0f64.sqrt() - 8.0f64.sqrt()).powi(2))).abs() < 1e-12, "{d}");
        let x: Vec<Vec<f64>> =
            (0..20).map(|i| vec![(i as f64).sin(), (i as f64 * 0.7).cos(), i as f64 / 10.0]).collect();
        assert!(frechet_distance(&x, &x).unwrap().abs() < 1e-9);
        assert_eq!(frechet_distance(&x[..1], &x), Err(MetricError::Features(1, 20)));
    }
}
