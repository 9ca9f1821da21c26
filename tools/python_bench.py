"""Control steps per second of Python LIBERO on one task, as `libero-integral bench` measures
ours: init state 0, 10 dummy actions, then STEPS uniform random actions, timed; with cameras,
agentview and wrist at SIZE² are rendered every step (LIBERO's observations). Prints one JSON
line. Run by benchmark/compare_python.sh.

    MUJOCO_GL=egl python tools/python_bench.py SUITE/TASK STEPS SIZE cameras|none
"""
import json
import os
import sys
import time

import numpy as np
from libero.libero import get_libero_path
from libero.libero.envs.env_wrapper import ControlEnv


def main():
    task, steps, size, cameras = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "cameras"
    t0 = time.perf_counter()
    env = ControlEnv(
        bddl_file_name=os.path.join(get_libero_path("bddl_files"), task + ".bddl"),
        has_renderer=False,
        has_offscreen_renderer=cameras,
        use_camera_obs=cameras,
        camera_names=["agentview", "robot0_eye_in_hand"],
        camera_heights=size,
        camera_widths=size,
    )
    env.reset()
    states = np.load(os.path.join(get_libero_path("init_states"), task + ".pruned_init.npz"))["states"]
    env.set_init_state(states[0])
    for _ in range(10):
        env.step([0, 0, 0, 0, 0, 0, -1])
    setup = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        a = np.concatenate([rng.uniform(-1, 1, 6), [rng.choice([-1.0, 1.0])]])
        env.step(a)
    seconds = time.perf_counter() - t0
    print(json.dumps({"task": task, "steps": steps, "seconds": seconds, "setup_seconds": setup, "steps_per_second": steps / seconds}))
    env.close()


if __name__ == "__main__":
    main()
