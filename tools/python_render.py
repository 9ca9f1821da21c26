"""Renders Python LIBERO's agentview and wrist images of init state 0, upright, for comparing
with `libero-integral render` (see README, "Parity with Python LIBERO").

    MUJOCO_GL=egl python tools/python_render.py OUT_DIR SUITE/TASK [SUITE/TASK ...]
"""
import os
import sys

import numpy as np
from PIL import Image
from libero.libero import get_libero_path
from libero.libero.envs import OffScreenRenderEnv


def main():
    out = sys.argv[1]
    bddl_root = get_libero_path("bddl_files")
    init_root = get_libero_path("init_states")
    for task in sys.argv[2:]:
        env = OffScreenRenderEnv(bddl_file_name=os.path.join(bddl_root, task + ".bddl"), camera_heights=256, camera_widths=256)
        states = np.load(os.path.join(init_root, task + ".pruned_init.npz"))["states"]
        env.reset()
        obs = env.set_init_state(states[0])
        d = os.path.join(out, task.replace("/", "__"))
        os.makedirs(d, exist_ok=True)
        Image.fromarray(obs["agentview_image"][::-1]).save(os.path.join(d, "agentview.png"))
        Image.fromarray(obs["robot0_eye_in_hand_image"][::-1]).save(os.path.join(d, "wrist.png"))
        print(task, "ok", flush=True)
        env.close()


if __name__ == "__main__":
    main()
