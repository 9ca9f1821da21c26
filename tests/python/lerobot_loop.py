"""Run by tests/python.rs in the venv holding the built wheel.

argv: TASK_INDEX
LeRobot's `lerobot-eval` rollout loop (`lerobot.scripts.lerobot_eval.rollout`, LeRobot 0.6.1) with
the policy and the torch conversions left out, on `libero_integral.lerobot.make_env`:
- the observation layout is LeRobot `LiberoEnv`'s;
- rollout `k`'s environment `i` equals a serial Gymnasium environment from init state
  `i + k * n_envs` after LIBERO's 10 dummy steps, image for image;
- an environment that ended stays as it ended until the next reset, and the loop ends when all did.
"""
import sys

import numpy as np

import libero_integral
from libero_integral.lerobot import DUMMY_ACTION, NEW_ROLLOUT_OPTION, make_env

SUITE = "libero_object"
N_ENVS = 2
SIZE = 32


def policy(step, n):
    """A fixed, varied action per step and environment."""
    s = np.sin(0.7 * step + np.arange(n))[:, None]
    return np.concatenate([0.3 * s, -0.2 * s, 0.1 + 0 * s, 0.05 * s, 0 * s, -0.05 + 0 * s, np.where(step < 6, -1.0, 1.0) + 0 * s], axis=1)


def rollout(env, seeds):
    """lerobot-eval's loop: reset with seeds, read the task and the step cap, step until all done."""
    observation, info = env.reset(seed=seeds, options={NEW_ROLLOUT_OPTION: True})
    frames = [observation]
    task = list(env.call("task_description"))
    assert len(task) == env.num_envs and task[0]
    max_steps = env.call("_max_episode_steps")[0]
    done = np.array([False] * env.num_envs)
    step, successes = 0, []
    while not np.all(done) and step < max_steps:
        action = policy(step, env.num_envs)
        assert action.ndim == 2
        observation, reward, terminated, truncated, info = env.step(action)
        frames.append(observation)
        successes.append(info["is_success"].tolist())
        done = terminated | truncated | done
        step += 1
    return frames, info, step


def main(task_index):
    task_index = int(task_index)
    envs = make_env(n_envs=N_ENVS, suite=SUITE, tasks=[task_index], size=SIZE, episode_length=12)
    assert list(envs) == [SUITE] and list(envs[SUITE]) == [task_index]
    env = envs[SUITE][task_index]
    space = env.single_observation_space
    assert set(space["pixels"].spaces) == {"image", "image2"}
    assert set(space["robot_state"].spaces) == {"eef", "gripper", "joints"}
    assert space["robot_state"]["eef"]["mat"].shape == (3, 3)

    task_id = libero_integral.task_ids(SUITE)[task_index]
    for k in range(2):
        seeds = [10 * k + i for i in range(N_ENVS)]
        frames, info, steps = rollout(env, seeds)
        assert steps == 12, steps
        last = frames[-1]
        for i in range(N_ENVS):
            # The same rollout on its own: init state i + k * n_envs, LIBERO's dummy steps, then the actions.
            serial = libero_integral.make(task_id, size=SIZE)
            obs, _ = serial.reset(seed=seeds[i], options={"init_state_id": i + k * N_ENVS})
            for _ in range(10):
                obs, *_ = serial.step(DUMMY_ACTION)
            assert np.array_equal(frames[0]["pixels"]["image"][i], obs["agentview_image"]), (k, i, "after the wait")
            for t in range(steps):
                obs, *_ = serial.step(policy(t, N_ENVS)[i])
                f = frames[t + 1]
                assert np.array_equal(f["pixels"]["image"][i], obs["agentview_image"]), (k, i, t)
                assert np.array_equal(f["pixels"]["image2"][i], obs["robot0_eye_in_hand_image"]), (k, i, t)
                assert np.array_equal(f["robot_state"]["eef"]["pos"][i], obs["robot0_eef_pos"]), (k, i, t)
                assert np.array_equal(f["robot_state"]["joints"]["pos"][i], obs["robot0_joint_pos"]), (k, i, t)
            mat = last["robot_state"]["eef"]["mat"][i]
            assert np.abs(mat @ mat.T - np.eye(3)).max() < 1e-9 and abs(np.linalg.det(mat) - 1) < 1e-9
        assert not info["is_success"].any()
    # Stepped past its end, an environment keeps its last observation and its flags.
    _, _, terminated, truncated, _ = env.step(policy(0, N_ENVS))
    again, _, terminated2, truncated2, _ = env.step(policy(1, N_ENVS))
    assert truncated.all() and truncated2.all() and not terminated2.any()
    assert np.array_equal(again["pixels"]["image"], last["pixels"]["image"])
    env.close()
    print("a LeRobot-style rollout loop runs and equals serial episodes")


if __name__ == "__main__":
    main(*sys.argv[1:2])
