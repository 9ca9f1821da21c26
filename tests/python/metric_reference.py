"""Independent references for the world-model metrics (`tests/metrics.rs`).

    python metric_reference.py DIR

DIR holds what the Rust test wrote: `pred.npy` and `truth.npy` (N x H x W x 3 uint8 frames),
`features_a.npy` and `features_b.npy` (float64 feature sets). This script writes into DIR three
small ONNX networks built here with `onnx.helper` (an LPIPS-like distance, an FID-like image
feature extractor, an FVD-like clip feature extractor, each with seeded random weights) and
prints one JSON object: their outputs under onnxruntime on the same frames, scikit-image's SSIM
and PSNR of each frame pair, and the Fréchet distance as pytorch-fid computes it with SciPy's
`sqrtm`, on the given feature sets and on onnxruntime's features of the frames.
"""

import json
import os
import sys

import numpy as np
import onnx
import onnxruntime
from onnx import TensorProto, helper, numpy_helper
from scipy import linalg
from skimage.metrics import peak_signal_noise_ratio, structural_similarity


def frechet(a, b):
    """pytorch-fid's calculate_frechet_distance on features' means and covariances."""
    mu1, mu2 = a.mean(axis=0), b.mean(axis=0)
    s1, s2 = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    covmean, _ = linalg.sqrtm(s1.dot(s2), disp=False)
    if not np.isfinite(covmean).all():
        offset = np.eye(s1.shape[0]) * 1e-6
        covmean = linalg.sqrtm((s1 + offset).dot(s2 + offset))
    covmean = covmean.real
    diff = mu1 - mu2
    return float(diff.dot(diff) + np.trace(s1) + np.trace(s2) - 2 * np.trace(covmean))


def weights(rng, name, shape):
    return numpy_helper.from_array(rng.normal(0, 0.5, shape).astype(np.float32), name)


def save(graph, path):
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, path)


def networks(out, h, w, t):
    rng = np.random.default_rng(7)
    f32 = TensorProto.FLOAT
    # LPIPS-like: the same conv + relu on both images, mean squared feature difference.
    conv = weights(rng, "w", (4, 3, 3, 3))
    nodes = [
        helper.make_node("Conv", ["in0", "w"], ["f0"], pads=[1, 1, 1, 1]),
        helper.make_node("Conv", ["in1", "w"], ["f1"], pads=[1, 1, 1, 1]),
        helper.make_node("Relu", ["f0"], ["r0"]),
        helper.make_node("Relu", ["f1"], ["r1"]),
        helper.make_node("Sub", ["r0", "r1"], ["d"]),
        helper.make_node("Mul", ["d", "d"], ["d2"]),
        helper.make_node("ReduceMean", ["d2"], ["distance"], axes=[1, 2, 3], keepdims=1),
    ]
    inputs = [helper.make_tensor_value_info(n, f32, [1, 3, h, w]) for n in ("in0", "in1")]
    save(helper.make_graph(nodes, "lpips_like", inputs, [helper.make_tensor_value_info("distance", f32, [1, 1, 1, 1])], [conv]), os.path.join(out, "lpips.onnx"))
    # FID-like: conv, relu, global average pool: 6 features per image.
    conv = weights(rng, "w", (6, 3, 3, 3))
    nodes = [
        helper.make_node("Conv", ["x", "w"], ["c"], strides=[2, 2]),
        helper.make_node("Relu", ["c"], ["r"]),
        helper.make_node("GlobalAveragePool", ["r"], ["p"]),
        helper.make_node("Flatten", ["p"], ["features"]),
    ]
    save(helper.make_graph(nodes, "fid_like", [helper.make_tensor_value_info("x", f32, [1, 3, h, w])], [helper.make_tensor_value_info("features", f32, [1, 6])], [conv]), os.path.join(out, "fid.onnx"))
    # FVD-like: a 3-D conv over time and space, relu, global average pool: 5 features per clip.
    conv = weights(rng, "w", (5, 3, 2, 3, 3))
    nodes = [
        helper.make_node("Conv", ["x", "w"], ["c"], strides=[1, 2, 2]),
        helper.make_node("Relu", ["c"], ["r"]),
        helper.make_node("GlobalAveragePool", ["r"], ["p"]),
        helper.make_node("Flatten", ["p"], ["features"]),
    ]
    save(helper.make_graph(nodes, "fvd_like", [helper.make_tensor_value_info("x", f32, [1, 3, t, h, w])], [helper.make_tensor_value_info("features", f32, [1, 5])], [conv]), os.path.join(out, "fvd.onnx"))


def planes(frame, lo):
    """HWC uint8 -> 1 x 3 x H x W float32 with 0 -> lo and 255 -> 1, as the Rust side feeds."""
    x = frame.astype(np.float32) / 255.0
    return (lo + (1.0 - lo) * x).transpose(2, 0, 1)[None]


def main():
    out = sys.argv[1]
    pred, truth = np.load(os.path.join(out, "pred.npy")), np.load(os.path.join(out, "truth.npy"))
    n, h, w, _ = pred.shape
    t = n // 2
    networks(out, h, w, t)
    run = lambda name, feeds: onnxruntime.InferenceSession(os.path.join(out, name), providers=["CPUExecutionProvider"]).run(None, feeds)[0]
    lpips = [float(run("lpips.onnx", {"in0": planes(p, -1.0), "in1": planes(q, -1.0)}).reshape(-1)[0]) for p, q in zip(pred, truth)]
    fid_pred = np.stack([run("fid.onnx", {"x": planes(p, 0.0)}).reshape(-1) for p in pred]).astype(np.float64)
    fid_truth = np.stack([run("fid.onnx", {"x": planes(q, 0.0)}).reshape(-1) for q in truth]).astype(np.float64)
    clip = lambda frames: np.concatenate([planes(f, -1.0) for f in frames], axis=0).transpose(1, 0, 2, 3)[None]
    fvd = [run("fvd.onnx", {"x": clip(frames[k * t : (k + 1) * t])}).reshape(-1).tolist() for frames in (pred, truth) for k in range(2)]
    a, b = np.load(os.path.join(out, "features_a.npy")), np.load(os.path.join(out, "features_b.npy"))
    print(json.dumps({
        "ssim": [float(structural_similarity(p, q, gaussian_weights=True, channel_axis=2, data_range=255)) for p, q in zip(pred, truth)],
        "psnr": [float(peak_signal_noise_ratio(q, p, data_range=255)) for p, q in zip(pred, truth)],
        "frechet": frechet(a, b),
        "lpips": lpips,
        "fid_features": fid_pred.tolist(),
        "fid": frechet(fid_pred, fid_truth),
        "fvd_features": fvd,
    }))


if __name__ == "__main__":
    main()
