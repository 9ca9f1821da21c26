"""openpi's LIBERO client loop (examples/libero/main.py: wait 10 dummy steps, resize_with_pad to
224, the 8-D state, replan every 5 actions), with only the environment construction changed to
libero_integral's OffScreenRenderEnv. Run by tests/python.rs against tools/openpi_test_server.py.

argv: TASK PORT MAX_STEPS
"""
import collections
import math
import sys

import numpy as np
from openpi_client import image_tools, websocket_client_policy

import libero_integral

LIBERO_DUMMY_ACTION = [0.0] * 6 + [-1.0]


def _quat2axisangle(quat):
    # openpi's copy of robosuite's quat2axisangle (xyzw).
    if quat[3] > 1.0:
        quat[3] = 1.0
    elif quat[3] < -1.0:
        quat[3] = -1.0
    den = np.sqrt(1.0 - quat[3] * quat[3])
    if math.isclose(den, 0.0):
        return np.zeros(3)
    return (quat[:3] * 2.0 * math.acos(quat[3])) / den


def main(task, port, max_steps):
    client = websocket_client_policy.WebsocketClientPolicy("127.0.0.1", int(port))
    # The one changed line: LIBERO's OffScreenRenderEnv(bddl_file_name=..., camera_heights=256, camera_widths=256).
    env = libero_integral.OffScreenRenderEnv(task_id=task, camera_heights=256, camera_widths=256)
    env.seed(libero_integral.eval_stream(task, 0, 0))  # eval's seed 0, episode 0
    task_description = env.language_instruction
    initial_states = env.get_init_states()
    env.reset()
    action_plan = collections.deque()
    obs = env.set_init_state(initial_states[0])
    t, num_steps_wait, replan_steps, resize_size = 0, 10, 5, 224
    while t < int(max_steps) + num_steps_wait:
        if t < num_steps_wait:
            obs, reward, done, info = env.step(LIBERO_DUMMY_ACTION)
            t += 1
            continue
        img = np.ascontiguousarray(obs["agentview_image"][::-1, ::-1])
        wrist_img = np.ascontiguousarray(obs["robot0_eye_in_hand_image"][::-1, ::-1])
        img = image_tools.convert_to_uint8(image_tools.resize_with_pad(img, resize_size, resize_size))
        wrist_img = image_tools.convert_to_uint8(image_tools.resize_with_pad(wrist_img, resize_size, resize_size))
        if not action_plan:
            element = {
                "observation/image": img,
                "observation/wrist_image": wrist_img,
                "observation/state": np.concatenate((obs["robot0_eef_pos"], _quat2axisangle(obs["robot0_eef_quat"]), obs["robot0_gripper_qpos"])),
                "prompt": str(task_description),
            }
            action_chunk = client.infer(element)["actions"]
            action_plan.extend(action_chunk[:replan_steps])
        action = action_plan.popleft()
        obs, reward, done, info = env.step(action.tolist())
        if done:
            break
        t += 1
    print("openpi loop done")


if __name__ == "__main__":
    main(*sys.argv[1:4])
