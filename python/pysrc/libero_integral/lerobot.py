"""LeRobot's face: the vector environments `lerobot-eval` rolls out, in the layout of LeRobot's own
`lerobot.envs.libero.LiberoEnv` (LeRobot 0.6.1), on libero-integral's Rust worker threads.

    from libero_integral.lerobot import make_env
    envs = make_env(n_envs=2, suite="libero_10")          # {suite: {task_index: VectorEnv}}

`make_env(n_envs, use_async_envs, cfg=None)` is also the entry point LeRobot's EnvHub calls in a
hub repository's `env.py` (`lerobot.envs.factory.make_env("user/repo", trust_remote_code=True)`);
`examples/lerobot/env.py` is such a file.

What matches LeRobot's `LiberoEnv` (the `pixels_agent_pos` observation type):
- observations `{"pixels": {"image": agentview, "image2": wrist}, "robot_state": {"eef": {pos,
  quat, mat}, "gripper": {qpos, qvel}, "joints": {pos, vel}}}`, images as MuJoCo renders them
  (LeRobot's `LiberoProcessorStep` turns them upright, as for Python LIBERO);
- `reset` starts environment `i` of `n_envs` from init state `i`, then `i + n_envs`, ... (its
  `_reset_stride`), and steps `num_steps_wait` LIBERO dummy actions before the first observation;
- `call("task_description")`, `call("task")`, `call("_max_episode_steps")`, `info["is_success"]`;
- an environment whose episode ended stays as it ended (same observation, `terminated` or
  `truncated` still set) until the next `reset`, as LeRobot's `FreezeAfterEpisodeEnd` keeps it.

What differs: the step cap is the task's own (LIBERO's, as `eval` uses: 220/280/300/520/400)
unless `episode_length=` is given, where LeRobot's table has 280 for libero_spatial.
"""
import gymnasium as gym
import numpy as np

from ._env import LiberoVectorEnv, task_ids

# LIBERO's dummy action (openpi's and LeRobot's `get_libero_dummy_action`): still arm, gripper open.
DUMMY_ACTION = [0.0] * 6 + [-1.0]
# LeRobot's option for a reset that starts a new rollout (`lerobot.envs.utils.NEW_ROLLOUT_OPTION`).
NEW_ROLLOUT_OPTION = "lerobot_new_rollout"


def quat_to_mat(q):
    """A rotation matrix from robosuite's xyzw quaternion (`robosuite.utils.transform_utils.quat2mat`)."""
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def lerobot_observation(obs):
    """LeRobot `LiberoEnv._format_raw_obs`'s layout from one LIBERO observation dictionary."""
    pixels = {}
    if "agentview_image" in obs:
        pixels["image"] = obs["agentview_image"]
    if "robot0_eye_in_hand_image" in obs:
        pixels["image2"] = obs["robot0_eye_in_hand_image"]
    return {
        "pixels": pixels,
        "robot_state": {
            "eef": {"pos": obs["robot0_eef_pos"], "quat": obs["robot0_eef_quat"], "mat": quat_to_mat(obs["robot0_eef_quat"])},
            "gripper": {"qpos": obs["robot0_gripper_qpos"], "qvel": obs["robot0_gripper_qvel"]},
            "joints": {"pos": obs["robot0_joint_pos"], "vel": obs["robot0_joint_vel"]},
        },
    }


def _box(value, dtype):
    return gym.spaces.Box(0, 255, value.shape, np.uint8) if dtype == np.uint8 else gym.spaces.Box(-np.inf, np.inf, value.shape, np.float64)


def _space(tree):
    if isinstance(tree, dict):
        return gym.spaces.Dict({k: _space(v) for k, v in tree.items()})
    return _box(tree, tree.dtype)


def _stack(trees):
    if isinstance(trees[0], dict):
        return {k: _stack([t[k] for t in trees]) for k in trees[0]}
    return np.stack(trees)


class LeRobotVectorEnv(gym.vector.VectorEnv):
    """`n_envs` rollouts of one task, as `lerobot-eval` steps them (see the module's docstring)."""

    metadata = {"render_fps": 20, "autoreset_mode": gym.vector.AutoresetMode.DISABLED}

    def __init__(self, task_id, n_envs=1, size=256, cameras=("agentview", "wrist"), episode_length=None, num_steps_wait=10, suite=None):
        self.num_envs = n_envs
        self.task = task_id
        self._args = dict(cameras=cameras, size=size, suite=suite)
        self._episode_length = episode_length
        self._num_steps_wait = num_steps_wait
        self._inner = None
        self._rollout = 0
        self._last = [None] * n_envs
        self._done = np.zeros(n_envs, bool)
        self._ended = (np.zeros(n_envs, bool), np.zeros(n_envs, bool))
        self._t = np.zeros(n_envs, np.int64)

    def _ensure(self):
        """The worker threads and their scenes, made on first use: a suite's environments are
        listed at once but rolled out one task after another, as LeRobot's are."""
        if self._inner is None:
            inner = LiberoVectorEnv([self.task] * self.num_envs, **self._args)
            self._space = _space(lerobot_observation(inner._run([("start", 0, 0, 0)] * self.num_envs)[0][0]))
            self._inner = inner
        return self._inner

    @property
    def single_observation_space(self):
        self._ensure()
        return self._space

    @property
    def observation_space(self):
        return gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)

    @property
    def single_action_space(self):
        return gym.spaces.Box(-1.0, 1.0, (7,), np.float32)

    @property
    def action_space(self):
        return gym.vector.utils.batch_space(self.single_action_space, self.num_envs)

    @property
    def task_description(self):
        return self._ensure()._vec.instructions[0]

    @property
    def _max_episode_steps(self):
        return int(self._episode_length or self._ensure()._max_steps[0])

    def reset(self, *, seed=None, options=None):
        seeds = [None] * self.num_envs if seed is None else (list(seed) if np.ndim(seed) else [seed + i for i in range(self.num_envs)])
        seeds = [0 if s is None else int(s) for s in seeds]
        count = self._ensure()._vec.init_counts[0]
        inits = [(i + self._rollout * self.num_envs) % count for i in range(self.num_envs)]
        self._rollout += 1
        observations, _ = self._inner._run([("start", int(inits[i]), int(seeds[i]), 0) for i in range(self.num_envs)])
        for _ in range(self._num_steps_wait):
            observations, _ = self._inner._run([("step", DUMMY_ACTION)] * self.num_envs)
        self._last = [lerobot_observation(o) for o in observations]
        self._done[:] = False
        self._ended = (np.zeros(self.num_envs, bool), np.zeros(self.num_envs, bool))
        self._t[:] = 0
        return _stack(self._last), {"is_success": np.zeros(self.num_envs, bool), "init_state_id": np.array(inits)}

    def step(self, actions):
        self._ensure()
        actions = np.asarray(actions, np.float64)
        commands = [("hold",) if self._done[i] else ("step", [float(a) for a in actions[i]]) for i in range(self.num_envs)]
        observations, success = self._inner._run(commands)
        running = ~self._done
        self._t += running
        terminated, truncated = self._ended
        terminated = terminated | (running & success)
        truncated = truncated | (running & ~success & (self._t >= self._max_episode_steps))
        for i, o in enumerate(observations):
            if o is not None:
                self._last[i] = lerobot_observation(o)
        self._ended = (terminated, truncated)
        self._done = terminated | truncated
        reward = (running & success).astype(np.float64)
        return _stack(self._last), reward, terminated.copy(), truncated.copy(), {"is_success": terminated.copy()}

    def call(self, name, *args, **kwargs):
        if name in ("task_description", "task", "_max_episode_steps"):
            return (getattr(self, name),) * self.num_envs
        raise AttributeError(f"LeRobotVectorEnv exposes task_description, task and _max_episode_steps, not {name!r}")

    def get_attr(self, name):
        return self.call(name)

    def close_extras(self, **kwargs):
        if self._inner is not None:
            self._inner.close()
            self._inner = None


def make_env(n_envs=1, use_async_envs=False, cfg=None, suite="libero_10", tasks=None, size=256, episode_length=None):
    """LeRobot's `{suite: {task_index: VectorEnv}}` for a libero-integral suite (any of the CLI's:
    `libero_10`, `integral`, `plus:camera,level=5`, ...), `n_envs` rollouts per task.
    `use_async_envs` is accepted and ignored: the environments always run on Rust threads.
    `cfg` (LeRobot's EnvHub passes its `EnvConfig`) may carry `task` (a suite) and
    `observation_height`; explicit arguments win over it."""
    if n_envs < 1:
        raise ValueError(f"n_envs must be at least 1, got {n_envs}")
    if cfg is not None:
        suite = getattr(cfg, "task", None) or suite
        size = getattr(cfg, "observation_height", None) or size
        episode_length = getattr(cfg, "episode_length", None) or episode_length
    ids = task_ids(suite)
    picked = range(len(ids)) if tasks is None else [int(t) for t in tasks]
    return {suite: {k: LeRobotVectorEnv(ids[k], n_envs=n_envs, size=size, episode_length=episode_length) for k in picked}}
