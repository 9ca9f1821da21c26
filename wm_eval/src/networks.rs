//! The learned metrics, LPIPS, FID and FVD, on pretrained networks the user exports to ONNX
//! (`wm-eval --metric-model lpips=FILE.onnx`; they cannot be downloaded here), run with tract.
//!
//! Why tract: it is pure Rust, so it builds wherever cargo does and needs no onnxruntime shared
//! library installed or found at run time; it runs the convolutional networks these metrics
//! use (AlexNet/VGG for LPIPS, Inception-v3, I3D) on the CPU, which is fast enough for the
//! hundreds of clips a table is made of.
//!
//! What each file must be (docs: "Scoring world models" says how to export them):
//! - `lpips`: inputs two images, float32 1×3×H×W in [-1, 1] (the `lpips` package's
//!   convention), output the distance (any shape holding one number);
//! - `fid`: input one image, float32 1×3×H×W in [0, 1] (pytorch-fid's `InceptionV3` with
//!   `normalize_input`, `resize_input`), output its features (pool3, 2048 numbers);
//! - `fvd`: input one clip, float32 1×3×T×H×W in [-1, 1] (StyleGAN-V's I3D with
//!   `rescale=False, resize=False, return_features=True`), output its features (400 numbers).
//!
//! Frames are given at the scoring size (224²), channels first; a network that needs another
//! size resizes inside its graph, as the exports in the docs do.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use libero_interface::RgbImage;
use tract_onnx::prelude::*;

#[derive(Debug, thiserror::Error)]
pub enum NetworkError {
    #[error("{path}: {detail}")]
    Model { path: String, detail: String },
    #[error("--metric-model {0}: expected lpips=FILE.onnx, fid=FILE.onnx or fvd=FILE.onnx")]
    Spec(String),
}

/// Which learned metric a network computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Metric {
    Lpips,
    Fid,
    Fvd,
}

impl Metric {
    pub fn name(self) -> &'static str {
        match self {
            Metric::Lpips => "lpips",
            Metric::Fid => "fid",
            Metric::Fvd => "fvd",
        }
    }
}

/// An ONNX network, optimized once per input shape it is run on.
pub struct Network {
    path: PathBuf,
    /// As read from the file, before input shapes are set.
    model: InferenceModel,
    plans: HashMap<Vec<Vec<usize>>, Arc<TypedRunnableModel>>,
}

impl Network {
    /// Reads `path` now, so that a missing or malformed file fails before any clip is scored.
    pub fn load(path: &Path) -> Result<Network, NetworkError> {
        let model = tract_onnx::onnx().model_for_path(path).map_err(|e| model_error(path, e))?;
        Ok(Network { path: path.to_path_buf(), model, plans: HashMap::new() })
    }

    /// Runs the network on float32 inputs of the given shapes; the first output, flattened.
    pub fn run(&mut self, inputs: Vec<(Vec<usize>, Vec<f32>)>) -> Result<Vec<f32>, NetworkError> {
        let shapes: Vec<Vec<usize>> = inputs.iter().map(|(s, _)| s.clone()).collect();
        if !self.plans.contains_key(&shapes) {
            let mut model = self.model.clone();
            for (i, s) in shapes.iter().enumerate() {
                model = model.with_input_fact(i, f32::fact(s).into()).map_err(|e| model_error(&self.path, e))?;
            }
            let plan =
                model.into_optimized().and_then(|m| m.into_runnable()).map_err(|e| model_error(&self.path, e))?;
            self.plans.insert(shapes.clone(), plan);
        }
        let tensors: TVec<TValue> = inputs
            .into_iter()
            .map(|(s, v)| Tensor::from_shape(&s, &v).map(|t| t.into_tvalue()))
            .collect::<TractResult<_>>()
            .map_err(|e| model_error(&self.path, e))?;
        let out = self.plans[&shapes].run(tensors).map_err(|e| model_error(&self.path, e))?;
        let first = out.first().ok_or_else(|| model_error(&self.path, "the network has no output"))?;
        let view = first.to_plain_array_view::<f32>().map_err(|e| model_error(&self.path, e))?;
        Ok(view.iter().copied().collect())
    }
}

fn model_error(path: &Path, e: impl std::fmt::Display) -> NetworkError {
    NetworkError::Model { path: path.display().to_string(), detail: e.to_string() }
}

/// An image as channels-first floats: `lo` for 0, 1 for 255.
fn planes(img: &RgbImage, lo: f32) -> Vec<f32> {
    let n = img.width * img.height;
    let mut out = vec![0.0; 3 * n];
    for (i, px) in img.data.chunks_exact(3).enumerate() {
        for c in 0..3 {
            out[c * n + i] = lo + (1.0 - lo) * px[c] as f32 / 255.0;
        }
    }
    out
}

/// LPIPS between two frames.
pub fn lpips(net: &mut Network, a: &RgbImage, b: &RgbImage) -> Result<f64, NetworkError> {
    let shape = vec![1, 3, a.height, a.width];
    let out = net.run(vec![(shape.clone(), planes(a, -1.0)), (shape, planes(b, -1.0))])?;
    match out[..] {
        [d] => Ok(d as f64),
        _ => Err(model_error(&net.path, format!("LPIPS gave {} numbers for one pair, expected 1", out.len()))),
    }
}

/// A frame's features for FID.
pub fn image_features(net: &mut Network, img: &RgbImage) -> Result<Vec<f64>, NetworkError> {
    Ok(net.run(vec![(vec![1, 3, img.height, img.width], planes(img, 0.0))])?.into_iter().map(f64::from).collect())
}

/// A clip's features for FVD: its frames stacked along time (channels, time, height, width).
pub fn video_features(net: &mut Network, frames: &[RgbImage]) -> Result<Vec<f64>, NetworkError> {
    let (t, h, w) = (frames.len(), frames[0].height, frames[0].width);
    let per: Vec<Vec<f32>> = frames.iter().map(|f| planes(f, -1.0)).collect();
    let mut data = Vec::with_capacity(3 * t * h * w);
    for c in 0..3 {
        for f in &per {
            data.extend_from_slice(&f[c * h * w..(c + 1) * h * w]);
        }
    }
    Ok(net.run(vec![(vec![1, 3, t, h, w], data)])?.into_iter().map(f64::from).collect())
}

/// `--metric-model KIND=FILE`.
pub fn parse(spec: &str) -> Result<(Metric, PathBuf), NetworkError> {
    let (kind, file) = spec.split_once('=').ok_or_else(|| NetworkError::Spec(spec.to_string()))?;
    let metric = match kind {
        "lpips" => Metric::Lpips,
        "fid" => Metric::Fid,
        "fvd" => Metric::Fvd,
        _ => return Err(NetworkError::Spec(spec.to_string())),
    };
    Ok((metric, PathBuf::from(file)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn images_become_channels_first_in_the_metric_s_range() {
        let img = RgbImage { width: 2, height: 1, data: vec![0, 255, 51, 255, 0, 102] };
        assert_eq!(planes(&img, 0.0), vec![0.0, 1.0, 1.0, 0.0, 0.2, 0.4]);
        assert_eq!(planes(&img, -1.0)[..2], [-1.0, 1.0]);
        assert_eq!(parse("fvd=i3d.onnx").unwrap(), (Metric::Fvd, PathBuf::from("i3d.onnx")));
        assert!(parse("kid=x.onnx").is_err() && parse("lpips").is_err());
        assert!(matches!(Network::load(Path::new("/nonexistent.onnx")), Err(NetworkError::Model { .. })));
    }
}
