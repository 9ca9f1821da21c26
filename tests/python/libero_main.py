"""An evaluation script written against LIBERO's own API, used as openpi's LIBERO client
(`examples/libero/main.py`) uses it: the same imports, the same calls with the same keyword
arguments, the same observation keys and prompt. It has no libero-integral import: run it with
Python LIBERO installed, or on libero-integral through the launcher:

    python -m libero_integral.as_libero [--tasks I] tests/python/libero_main.py --port P \
        [--task-suite-name libero_goal] [--num-trials-per-task 1] [--seed 7] [--max-steps N] \
        [--images-at-decisions] [--task-ids I,J]

Like openpi's loop it waits 10 dummy steps, reads the agentview image after every step (a replay
video's frames), reads both images at every policy step, resizes them with padding to 224 and
sends the 8-D state and `task.language`, replanning every 5 actions. `--images-at-decisions`
reads images only when it asks the policy and keeps no video (the other common loop). Prints one
JSON line of totals at the end.
"""
import argparse
import collections
import json
import math
import pathlib
import time

import numpy as np
from libero.libero import benchmark
from libero.libero import get_libero_path
from libero.libero.envs import OffScreenRenderEnv
from openpi_client import image_tools
from openpi_client import websocket_client_policy

DUMMY_ACTION = [0.0] * 6 + [-1.0]
RESOLUTION = 256
# openpi's step caps per suite (longest training demo plus a margin).
STEP_CAPS = {"libero_spatial": 220, "libero_object": 280, "libero_goal": 300, "libero_10": 520, "libero_90": 400}


def axis_angle(quat):
    """robosuite's `quat2axisangle` of an xyzw quaternion."""
    w = min(max(quat[3], -1.0), 1.0)
    den = np.sqrt(1.0 - w * w)
    if math.isclose(den, 0.0):
        return np.zeros(3)
    return quat[:3] * 2.0 * math.acos(w) / den


def make_env(task, seed):
    bddl = pathlib.Path(get_libero_path("bddl_files")) / task.problem_folder / task.bddl_file
    env = OffScreenRenderEnv(bddl_file_name=bddl, camera_heights=RESOLUTION, camera_widths=RESOLUTION)
    env.seed(seed)
    return env, task.language


def run(args):
    suite = benchmark.get_benchmark_dict()[args.task_suite_name]()
    max_steps = args.max_steps or STEP_CAPS[args.task_suite_name]
    client = websocket_client_policy.WebsocketClientPolicy(args.host, args.port)
    episodes = successes = steps = frames = 0
    started = time.perf_counter()
    for task_id in range(suite.n_tasks):
        if args.task_ids and task_id not in args.task_ids:
            continue
        task = suite.get_task(task_id)
        initial_states = suite.get_task_init_states(task_id)
        env, description = make_env(task, args.seed)
        for episode in range(args.num_trials_per_task):
            env.reset()
            plan = collections.deque()
            obs = env.set_init_state(initial_states[episode])
            video = []
            t, done = 0, False
            while t < max_steps + args.num_steps_wait:
                if t < args.num_steps_wait:
                    obs, reward, done, info = env.step(DUMMY_ACTION)
                    if not args.images_at_decisions:
                        video.append(np.ascontiguousarray(obs["agentview_image"][::-1, ::-1]))
                    t += 1
                    continue
                if not (args.images_at_decisions and plan):
                    image = np.ascontiguousarray(obs["agentview_image"][::-1, ::-1])
                    wrist = np.ascontiguousarray(obs["robot0_eye_in_hand_image"][::-1, ::-1])
                    image = image_tools.convert_to_uint8(image_tools.resize_with_pad(image, args.resize_size, args.resize_size))
                    wrist = image_tools.convert_to_uint8(image_tools.resize_with_pad(wrist, args.resize_size, args.resize_size))
                if not plan:
                    element = {
                        "observation/image": image,
                        "observation/wrist_image": wrist,
                        "observation/state": np.concatenate((obs["robot0_eef_pos"], axis_angle(obs["robot0_eef_quat"]), obs["robot0_gripper_qpos"])),
                        "prompt": str(description),
                    }
                    chunk = client.infer(element)["actions"]
                    assert len(chunk) >= args.replan_steps, f"a chunk of {len(chunk)} actions, replanning every {args.replan_steps}"
                    plan.extend(chunk[: args.replan_steps])
                action = plan.popleft()
                obs, reward, done, info = env.step(action.tolist())
                if not args.images_at_decisions:
                    video.append(np.ascontiguousarray(obs["agentview_image"][::-1, ::-1]))
                steps += 1
                if done:
                    successes += 1
                    break
                t += 1
            episodes += 1
            frames += len(video)
        env.close()
    seconds = time.perf_counter() - started
    print(json.dumps({"episodes": episodes, "successes": successes, "policy_steps": steps, "video_frames": frames, "seconds": seconds}))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--resize-size", type=int, default=224)
    p.add_argument("--replan-steps", type=int, default=5)
    p.add_argument("--task-suite-name", default="libero_goal")
    p.add_argument("--num-steps-wait", type=int, default=10)
    p.add_argument("--num-trials-per-task", type=int, default=1)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--max-steps", type=int, default=0, help="0: openpi's cap for the suite")
    p.add_argument("--images-at-decisions", action="store_true", help="read images only when the policy is asked, and keep no video")
    p.add_argument("--task-ids", type=lambda s: [int(w) for w in s.split(",")], default=None, help="run only these task indices of the suite")
    run(p.parse_args())


if __name__ == "__main__":
    main()
