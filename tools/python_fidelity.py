"""Image fidelity against Python LIBERO: renders agentview and the wrist camera at init state 0
(after LIBERO's reset, with the fixture poses it drew), writes them with a `--set` file holding
those fixture poses, and, given our renders of the same state, prints PSNR and SSIM per camera.
Run by benchmark/compare_python.sh.

    MUJOCO_GL=egl python tools/python_fidelity.py render OUT_DIR SUITE/TASK SIZE
    python tools/python_fidelity.py compare PYTHON_DIR OURS_DIR
"""
import json
import os
import sys

import numpy as np
from PIL import Image

CAMERAS = [("agentview", "agentview_image"), ("wrist", "robot0_eye_in_hand_image")]


def render(out, task, size):
    from libero.libero import get_libero_path
    from libero.libero.envs import OffScreenRenderEnv

    env = OffScreenRenderEnv(bddl_file_name=os.path.join(get_libero_path("bddl_files"), task + ".bddl"), camera_heights=size, camera_widths=size)
    states = np.load(os.path.join(get_libero_path("init_states"), task + ".pruned_init.npz"))["states"]
    env.reset()
    inner = env.env
    fixtures = {}
    for name, obj in inner.fixtures_dict.items():
        bid = inner.sim.model.body_name2id(obj.root_body)
        fixtures[name] = {"pos": inner.sim.model.body_pos[bid].tolist(), "quat": inner.sim.model.body_quat[bid].tolist()}
    obs = env.set_init_state(states[0])
    os.makedirs(out, exist_ok=True)
    for name, key in CAMERAS:
        Image.fromarray(obs[key][::-1]).save(os.path.join(out, name + ".png"))
    with open(os.path.join(out, "set.json"), "w") as f:
        json.dump({"fixtures": fixtures}, f)
    env.close()


def gaussian_filter(img, sigma=1.5, radius=5):
    x = np.arange(-radius, radius + 1)
    k = np.exp(-(x**2) / (2 * sigma**2))
    k /= k.sum()
    img = np.apply_along_axis(lambda r: np.convolve(r, k, mode="valid"), 0, img)
    return np.apply_along_axis(lambda r: np.convolve(r, k, mode="valid"), 1, img)


def ssim(a, b):
    """Wang et al. 2004 on luma, 11×11 Gaussian window (σ = 1.5), mean over the valid region."""
    luma = lambda im: im.astype(np.float64) @ np.array([0.299, 0.587, 0.114])
    a, b = luma(a), luma(b)
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2
    mu_a, mu_b = gaussian_filter(a), gaussian_filter(b)
    var_a = gaussian_filter(a * a) - mu_a**2
    var_b = gaussian_filter(b * b) - mu_b**2
    cov = gaussian_filter(a * b) - mu_a * mu_b
    return float(np.mean(((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / ((mu_a**2 + mu_b**2 + c1) * (var_a + var_b + c2))))


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else float(10 * np.log10(255.0**2 / mse))


def compare(python_dir, ours_dir):
    for name, _ in CAMERAS:
        a = np.asarray(Image.open(os.path.join(python_dir, name + ".png")).convert("RGB"))
        b = np.asarray(Image.open(os.path.join(ours_dir, name + ".png")).convert("RGB"))
        print(json.dumps({"camera": name, "psnr": round(psnr(a, b), 2), "ssim": round(ssim(a, b), 4)}))


if __name__ == "__main__":
    if sys.argv[1] == "render":
        render(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    else:
        compare(sys.argv[2], sys.argv[3])
