//! The world-model metrics against independent implementations on the same inputs
//! (`tests/python/metric_reference.py`, in a venv of pinned PyPI packages): SSIM and PSNR
//! against scikit-image, the Fréchet distance against pytorch-fid's formula on SciPy's `sqrtm`,
//! and ONNX networks the script builds (LPIPS-, FID- and FVD-like) run by tract against
//! onnxruntime, with the arithmetic on their outputs (the distance, FID, FVD) checked too.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

use common::{stderr, tmp};
use libero_interface::RgbImage;
use libero_wm_eval::networks;
use libero_world_models::metrics;
use serde_json::Value;

const PACKAGES: [&str; 5] =
    ["numpy==1.26.4", "scipy==1.13.1", "scikit-image==0.24.0", "onnx==1.17.0", "onnxruntime==1.20.1"];

fn python() -> PathBuf {
    common::venv("metrics-test-venv", &PACKAGES).join("bin").join("python")
}

/// A frame with smooth shading, edges and a little texture, as rendered scenes have; `shift`
/// moves it, as a predicted frame is off from the true one.
fn frame(t: usize, shift: f64) -> RgbImage {
    let (w, h) = (40, 32);
    let data = (0..w * h)
        .flat_map(|i| {
            let (x, y) = ((i % w) as f64 + shift, (i / w) as f64);
            let blob = if (x - 12.0 - t as f64).powi(2) + (y - 16.0).powi(2) < 40.0 { 90.0 } else { 0.0 };
            let texture = ((i * 2654435761) % 17) as f64;
            [
                60.0 + 2.0 * x + blob + texture,
                100.0 + 3.0 * (y / 4.0).sin() * 20.0 + texture,
                180.0 - 1.5 * y - blob / 2.0,
            ]
            .map(|v| v.clamp(0.0, 255.0) as u8)
        })
        .collect();
    RgbImage { width: w, height: h, data }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn metrics_agree_with_scikit_image_scipy_and_onnxruntime() {
    let dir = tmp("metrics");
    std::fs::create_dir_all(&dir).unwrap();
    // Eight predicted frames and their true ones: two clips of four for the FVD-like network.
    let truth: Vec<RgbImage> = (0..8).map(|t| frame(t, 0.0)).collect();
    let pred: Vec<RgbImage> = (0..8).map(|t| frame(t, 0.7 * t as f64 + 0.5)).collect();
    for (name, frames) in [("pred", &pred), ("truth", &truth)] {
        common::npy(
            &dir.join(format!("{name}.npy")),
            "|u1",
            &[8, 32, 40, 3],
            &frames.iter().flat_map(|f| f.data.clone()).collect::<Vec<_>>(),
        );
    }
    let features = |k: f64| -> Vec<Vec<f64>> {
        (0..40)
            .map(|i| {
                (0..16)
                    .map(|d| ((i * 16 + d) as f64 * k).sin() * (1.0 + d as f64 / 8.0) + d as f64 * 0.01 * k)
                    .collect()
            })
            .collect()
    };
    let (a, b) = (features(0.37), features(0.53));
    for (name, f) in [("features_a", &a), ("features_b", &b)] {
        common::npy(
            &dir.join(format!("{name}.npy")),
            "<f8",
            &[40, 16],
            &f.iter().flatten().flat_map(|v| v.to_le_bytes()).collect::<Vec<_>>(),
        );
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/metric_reference.py");
    let o = Command::new(python()).arg(&script).arg(&dir).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let r: Value = serde_json::from_slice(&o.stdout).unwrap();
    let list = |k: &str| -> Vec<f64> { r[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect() };

    for (i, (p, t)) in pred.iter().zip(&truth).enumerate() {
        let (ssim, psnr) = (metrics::ssim(p, t).unwrap(), metrics::psnr(p, t).unwrap());
        assert!(
            (ssim - list("ssim")[i]).abs() < 1e-4,
            "frame {i}: SSIM {ssim} against scikit-image's {}",
            list("ssim")[i]
        );
        assert!((psnr - list("psnr")[i]).abs() < 1e-6, "frame {i}: PSNR {psnr} against {}", list("psnr")[i]);
    }
    let fd = metrics::frechet_distance(&a, &b).unwrap();
    assert!(close(fd, r["frechet"].as_f64().unwrap(), 1e-4), "Fréchet distance {fd} against SciPy's {}", r["frechet"]);

    let mut lpips = networks::Network::load(&dir.join("lpips.onnx")).unwrap();
    for (i, (p, t)) in pred.iter().zip(&truth).enumerate() {
        let d = networks::lpips(&mut lpips, p, t).unwrap();
        assert!(
            close(d, list("lpips")[i], 1e-4),
            "frame {i}: the LPIPS-like distance {d} against onnxruntime's {}",
            list("lpips")[i]
        );
    }
    let mut fid = networks::Network::load(&dir.join("fid.onnx")).unwrap();
    let ours: Vec<Vec<f64>> = pred.iter().map(|p| networks::image_features(&mut fid, p).unwrap()).collect();
    for (i, f) in ours.iter().enumerate() {
        let theirs: Vec<f64> = r["fid_features"][i].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert!(
            f.len() == 6 && f.iter().zip(&theirs).all(|(x, y)| close(*x, *y, 1e-4)),
            "frame {i}: features {f:?} against onnxruntime's {theirs:?}"
        );
    }
    let truth_features: Vec<Vec<f64>> = truth.iter().map(|t| networks::image_features(&mut fid, t).unwrap()).collect();
    let our_fid = metrics::frechet_distance(&ours, &truth_features).unwrap();
    assert!(close(our_fid, r["fid"].as_f64().unwrap(), 1e-3), "FID-like {our_fid} against {}", r["fid"]);
    let mut fvd = networks::Network::load(&dir.join("fvd.onnx")).unwrap();
    for (k, clip) in [&pred[..4], &pred[4..], &truth[..4], &truth[4..]].iter().enumerate() {
        let f = networks::video_features(&mut fvd, clip).unwrap();
        let theirs: Vec<f64> = r["fvd_features"][k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert!(
            f.len() == 5 && f.iter().zip(&theirs).all(|(x, y)| close(*x, *y, 1e-4)),
            "clip {k}: features {f:?} against onnxruntime's {theirs:?}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
