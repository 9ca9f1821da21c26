"""Run by tests/python.rs in a venv holding the built wheel, gymnasium and mujoco==3.3.7.

argv: TASK RENDER_PNG TRACE_JSONL ACTIONS_JSON CLI_ERRORS_JSON
- an openpi-style LIBERO loop on OffScreenRenderEnv (reset, set_init_state, dummy steps, actions);
- its first image equals `render`'s, byte for byte, and every step's state equals `rollout`'s
  trace of the same actions (replayed) to 1e-9;
- Gymnasium's check_env on make();
- bad input raises ValueError with the command line's message.
"""
import json
import sys
import zlib

import numpy as np
from gymnasium.utils.env_checker import check_env

import libero_integral

IMAGES = ("agentview_image", "robot0_eye_in_hand_image")


def read_png(path):
    """An 8-bit RGB, non-interlaced PNG as libero-integral writes it."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    at, idat, width, height = 8, b"", 0, 0
    while at < len(data):
        n = int.from_bytes(data[at:at + 4], "big")
        kind, body = data[at + 4:at + 8], data[at + 8:at + 8 + n]
        if kind == b"IHDR":
            width, height = int.from_bytes(body[:4], "big"), int.from_bytes(body[4:8], "big")
            assert body[8:13] == bytes([8, 2, 0, 0, 0]), "8-bit RGB, no interlace"
        elif kind == b"IDAT":
            idat += body
        at += 12 + n
    raw = zlib.decompress(idat)
    stride = width * 3
    out = np.zeros((height, stride), np.int32)
    prev = np.zeros(stride, np.int32)
    for y in range(height):
        f, line = raw[y * (stride + 1)], np.frombuffer(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)], np.uint8).astype(np.int32)
        row = np.zeros(stride, np.int32)
        for x in range(stride):
            a = row[x - 3] if x >= 3 else 0
            b = prev[x]
            c = prev[x - 3] if x >= 3 else 0
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            row[x] = (line[x] + p) & 0xFF
        out[y], prev = row, row
    return out.reshape(height, width, 3).astype(np.uint8)


def check_object_keys(obs):
    """LIBERO's object observables (`_create_obj_sensors`): pos, quat, and the pose in the gripper's
    frame, concatenated per object in that order into `object-state`."""
    from libero_integral.lerobot import quat_to_mat
    names = [k[: -len("_to_robot0_eef_pos")] for k in obs if k.endswith("_to_robot0_eef_pos")]
    assert names, "objects have their pose in the gripper's frame"
    r_eef, p_eef = quat_to_mat(obs["robot0_eef_quat"]), obs["robot0_eef_pos"]
    state = []
    for n in names:
        rel_pos, rel_quat = obs[f"{n}_to_robot0_eef_pos"], obs[f"{n}_to_robot0_eef_quat"]
        assert np.abs(rel_pos - r_eef.T @ (obs[f"{n}_pos"] - p_eef)).max() < 1e-9, n
        assert np.abs(quat_to_mat(rel_quat) - r_eef.T @ quat_to_mat(obs[f"{n}_quat"])).max() < 1e-9 and rel_quat[3] >= 0, n
        state += [obs[f"{n}_pos"], obs[f"{n}_quat"], rel_pos, rel_quat]
    assert np.array_equal(np.concatenate(state), obs["object-state"])


def main(task, render_png, trace_file, actions_file, errors_file):
    trace = [json.loads(line) for line in open(trace_file)]
    actions = json.load(open(actions_file))
    upright = read_png(render_png)
    size = upright.shape[0]

    # openpi's examples/libero/main.py, with only the environment construction changed.
    env = libero_integral.OffScreenRenderEnv(task_id=task, camera_heights=size, camera_widths=size)
    env.seed(0)
    env.reset()
    states = env.get_init_states()
    obs = env.set_init_state(states[0])
    image = obs["agentview_image"]
    assert image.shape == (size, size, 3) and image.dtype == np.uint8
    assert np.array_equal(np.ascontiguousarray(image[::-1]), upright), "set_init_state's image is render's, as MuJoCo renders it"
    assert np.abs(obs["robot0_eef_pos"] - np.array(trace[0]["eef_pos"])).max() < 1e-9
    w, x, y, z = trace[0]["eef_quat"]
    assert np.abs(obs["robot0_eef_quat"] - np.array([x, y, z, w])).max() < 1e-9, "robosuite's xyzw"
    check_object_keys(obs)
    for t, action in enumerate(actions):
        obs, reward, done, info = env.step(action)
        line = trace[t + 1]
        for key, ours in (("eef_pos", "robot0_eef_pos"), ("joint_pos", "robot0_joint_pos"), ("gripper_qpos", "robot0_gripper_qpos")):
            assert np.abs(obs[ours] - np.array(line[key])).max() < 1e-9, (t, key)
        assert done == line["success"] and reward == float(line["success"])
    print(f"openpi-style loop: {len(actions)} steps equal to rollout's")

    # Images drawn when read are those drawn right away: every step's images read at once in one
    # episode, and in a second one of the same steps read only at the end, last step first.
    def episode():
        e = libero_integral.OffScreenRenderEnv(task_id=task, camera_heights=size, camera_widths=size)
        e.seed(0)
        e.reset()
        return e, [e.set_init_state(states[0])] + [e.step(a)[0] for a in actions]
    eager = [{k: o[k] for k in IMAGES} for o in episode()[1]]
    _, late = episode()
    for t in reversed(range(len(late))):
        for k in IMAGES:
            assert np.array_equal(late[t][k], eager[t][k]), (t, k)
    assert not np.array_equal(eager[0]["agentview_image"], eager[-1]["agentview_image"]), "the arm moved"
    print(f"images read {len(actions)} steps late equal those read at once")

    # Gymnasium.
    gym_env = libero_integral.make(task, size=32)
    check_env(gym_env, skip_render_check=True)
    obs, info = gym_env.reset(seed=0, options={"init_state_id": 1})
    assert info["max_steps"] == gym_env.max_steps and info["instruction"]
    obs, reward, terminated, truncated, info = gym_env.step(np.zeros(7))
    assert not terminated and not truncated
    print("check_env passes")

    # A vector environment of 2 on Rust threads gives the episodes of 2 serial ones.
    vec = libero_integral.LiberoVectorEnv([task, task], size=32)
    vec.reset(seed=[0, 1], options={"init_state_id": [0, 1]})
    serial = [libero_integral.make(task, size=32) for _ in range(2)]
    for i, e in enumerate(serial):
        e.reset(seed=i, options={"init_state_id": i})
    rng = np.random.default_rng(0)
    for t in range(8):
        actions = rng.uniform(-1, 1, (2, 7))
        batch, _, _, _, _ = vec.step(actions)
        for i, e in enumerate(serial):
            obs, _, _, _, _ = e.step(actions[i])
            for key, value in obs.items():
                assert np.array_equal(batch[key][i], value), (t, i, key)
    vec.close()
    print("a vector env of 2 on threads equals 2 serial envs")

    # Bad input: ValueError with the command line's message.
    expected = json.load(open(errors_file))
    for name, call, check in (
        ("unknown task", lambda: libero_integral.OffScreenRenderEnv(task_id="libero_goal/nope"), lambda m: m == expected["unknown_task"]),
        ("6-D action", lambda: env.step([0.0] * 6), lambda m: "has 6 values" in m and "7" in m),
        ("NaN action", lambda: env.step([0.0, 0.0, float("nan"), 0.0, 0.0, 0.0, -1.0]), lambda m: "NaN" in m),
    ):
        try:
            call()
        except ValueError as e:
            assert check(str(e)) and "\n" not in str(e), (name, str(e))
        else:
            raise AssertionError(f"{name}: no exception")
    print("bad input raises ValueError with the CLI's message")


if __name__ == "__main__":
    main(*sys.argv[1:6])
