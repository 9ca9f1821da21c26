"""Steady-state control steps per second of a Python loop on libero_integral (the Gymnasium face,
both cameras read every step, as LIBERO renders them; images are drawn when read), to set beside
`libero-integral bench` with the same cameras and size and beside Python LIBERO's `env.step`
(BENCHMARKS.md):

    python tools/python_loop_bench.py TASK --size 128 --steps 100
"""
import argparse
import json
import time

import numpy as np

import libero_integral


def main():
    p = argparse.ArgumentParser()
    p.add_argument("task")
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--cameras", default="agentview,wrist")
    args = p.parse_args()
    cameras = [c for c in args.cameras.split(",") if c and c != "none"]
    env = libero_integral.make(args.task, size=args.size, cameras=cameras)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    keys = [k for k in ("agentview_image", "robot0_eye_in_hand_image") if k in env.observation_space.spaces]

    def step():
        obs = env.step(rng.uniform(-1, 1, 7))[0]
        for k in keys:
            obs[k]

    for _ in range(10):  # warm-up
        step()
    t = time.perf_counter()
    for _ in range(args.steps):
        step()
    seconds = time.perf_counter() - t
    print(json.dumps({"task": args.task, "steps": args.steps, "size": args.size, "cameras": cameras, "steps_per_second": args.steps / seconds}))


if __name__ == "__main__":
    main()
