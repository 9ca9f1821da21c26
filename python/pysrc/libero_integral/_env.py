"""The two faces over `_native.Env`: LIBERO's `OffScreenRenderEnv` and a `gymnasium.Env`."""
import json

import gymnasium as gym
import numpy as np

from . import _native

IMAGE_KEYS = ("agentview_image", "robot0_eye_in_hand_image")
# robosuite's camera names for LIBERO's, ours for theirs.
CAMERAS = {"agentview": "agentview", "robot0_eye_in_hand": "wrist", "wrist": "wrist"}


def eval_stream(task_id, seed, episode):
    """The episode stream `libero-integral eval` uses for episode `episode` of seed `seed`: give it
    to `seed()` or `reset(seed=...)` to replay that episode (fixture placement, noise draws)."""
    return _native.eval_stream(task_id, int(seed), int(episode))


def task_ids(suite="integral"):
    """The task ids of a suite (`libero_goal`, `pro`, `plus:camera,level=5`, ...)."""
    return _native.task_ids(suite)


def init_states(task_id, suite=None):
    """A task's stored init states, shape (N, 1 + nq + nv), as LIBERO's `get_task_init_states`."""
    return np.asarray(_native.Env(task_id, 1, [], None, suite, False).init_states(), dtype=np.float64)


def _observation(raw, size):
    """LIBERO's observation dictionary from the native one (images and float64 vectors as bytes)."""
    obs = {}
    for key, value in raw.items():
        if key in IMAGE_KEYS:
            obs[key] = np.frombuffer(value, dtype=np.uint8).reshape(size, size, 3).copy()
        elif key == "tracks":
            obs[key] = json.loads(value)
        else:
            obs[key] = np.frombuffer(value, dtype=np.float64).copy()
    return obs


class OffScreenRenderEnv:
    """A stand-in for LIBERO's `libero.libero.envs.OffScreenRenderEnv`: `seed`, `reset`,
    `set_init_state`, the 4-tuple `step` (reward 1.0 and `done` on success), `check_success`,
    `close`. Images are square and come as MuJoCo renders them (bottom row first), so openpi's
    `[::-1, ::-1]` still applies.
    """

    # LIBERO's arguments that only say what an offscreen evaluation environment is anyway.
    _LIBERO_DEFAULTS = {"has_renderer", "has_offscreen_renderer", "use_camera_obs", "render_gpu_device_id", "hard_reset", "ignore_done", "horizon"}

    def __init__(self, task_id=None, camera_heights=128, camera_widths=128, camera_names=("agentview", "robot0_eye_in_hand"),
                 embodiment=None, suite=None, bddl_file_name=None, **kwargs):
        if task_id is None or bddl_file_name is not None:
            raise ValueError("OffScreenRenderEnv takes task_id= (a libero-integral task id such as 'libero_goal/put_the_bowl_on_the_plate'), not LIBERO's bddl_file_name=")
        unsupported = sorted(set(kwargs) - self._LIBERO_DEFAULTS)
        if unsupported:
            raise ValueError(f"OffScreenRenderEnv: unsupported argument(s) {', '.join(unsupported)} (embodiment= picks the robot)")
        if camera_heights != camera_widths:
            raise ValueError(f"images are square: camera_heights {camera_heights} != camera_widths {camera_widths}")
        unknown = [c for c in camera_names if c not in CAMERAS]
        if unknown:
            raise ValueError(f"unknown camera {unknown[0]!r} (cameras: agentview, robot0_eye_in_hand)")
        self._env = _native.Env(task_id, int(camera_heights), [CAMERAS[c] for c in camera_names], embodiment, suite, False)
        self._size = int(camera_heights)
        self._seed = 0
        self.language_instruction = self._env.instruction
        self.task_id = task_id

    def seed(self, seed):
        self._seed = int(seed)

    def reset(self):
        return _observation(self._env.start(init=0, seed=self._seed), self._size)

    def set_init_state(self, init_state):
        return _observation(self._env.start(state=[float(x) for x in np.asarray(init_state).ravel()], seed=self._seed), self._size)

    def step(self, action):
        raw, success = self._env.step(np.asarray(action, dtype=np.float64).ravel().tolist())
        return _observation(raw, self._size), float(success), bool(success), {}

    def check_success(self):
        return self._env.check_success()

    def get_init_states(self):
        return np.asarray(self._env.init_states(), dtype=np.float64)

    def close(self):
        self._env = None


def make(task_id, embodiment=None, cameras=("agentview", "wrist"), size=256, seed=None, variant=0, suite=None, tracks=False):
    """A `gymnasium.Env` on `task_id`: 5-tuple `step`, `terminated` on success, `truncated` at the
    task's step cap; `reset(options={"init_state_id": k})` picks the stored init state."""
    return LiberoEnv(task_id, embodiment=embodiment, cameras=cameras, size=size, seed=seed, variant=variant, suite=suite, tracks=tracks)


def _space(obs):
    spaces = {}
    for key, value in obs.items():
        if key in IMAGE_KEYS:
            spaces[key] = gym.spaces.Box(0, 255, value.shape, np.uint8)
        else:
            spaces[key] = gym.spaces.Box(-np.inf, np.inf, value.shape, np.float64)
    return gym.spaces.Dict(spaces)


class LiberoEnv(gym.Env):
    """A LIBERO task as a Gymnasium environment (see `make`). The instruction, LIBERO's
    `task.language`, the step cap and, with `tracks=True`, the ground-truth tracks are in `info`."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, task_id, embodiment=None, cameras=("agentview", "wrist"), size=256, seed=None, variant=0, suite=None, tracks=False, render_mode=None):
        self._env = _native.Env(task_id, int(size), [CAMERAS.get(c, c) for c in cameras], embodiment, suite, bool(tracks))
        self._size = int(size)
        self._seed = 0 if seed is None else int(seed)
        self._variant = int(variant)
        self.render_mode = render_mode
        self.task_id = task_id
        self.max_steps = self._env.max_steps
        self.action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
        self._observe(self._env.start(seed=self._seed, variant=self._variant))
        self._task_info = {"instruction": self._env.instruction, "libero_language": self._env.libero_language, "max_steps": self.max_steps}
        self.observation_space = _space(self._last)
        self._t = 0

    def _observe(self, raw):
        obs = _observation(raw, self._size)
        self._tracks = obs.pop("tracks", None)
        self._last = obs
        return obs

    def _info(self, **extra):
        info = {**self._task_info, **extra}
        if self._tracks is not None:
            info["tracks"] = self._tracks
        return info

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._seed = int(seed)
        init = int((options or {}).get("init_state_id", 0))
        obs = self._observe(self._env.start(init=init, seed=self._seed, variant=self._variant))
        self._t = 0
        self._task_info = {"instruction": self._env.instruction, "libero_language": self._env.libero_language, "max_steps": self.max_steps}
        return obs, self._info(init_state_id=init)

    def step(self, action):
        raw, success = self._env.step(np.asarray(action, dtype=np.float64).ravel().tolist())
        self._t += 1
        obs = self._observe(raw)
        return obs, float(success), bool(success), (not success) and self._t >= self.max_steps, self._info(success=bool(success))

    def render(self):
        image = self._last.get("agentview_image")
        return None if image is None else np.ascontiguousarray(image[::-1])

    def close(self):
        self._env = None


class LiberoVectorEnv(gym.vector.VectorEnv):
    """Several LIBERO tasks (or one task several times) stepped together on Rust worker threads,
    not Python processes. Batched observations are dicts of stacked arrays; an environment that
    terminated or truncated is reset on the next `step` (Gymnasium's next-step autoreset), from
    init state `init_state_id` + its index and seed `seed` + its index."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP}

    def __init__(self, task_ids, cameras=("agentview", "wrist"), size=256, embodiment=None, suite=None):
        self._vec = _native.VecEnv(list(task_ids), int(size), [CAMERAS.get(c, c) for c in cameras], embodiment, suite)
        self.num_envs = len(task_ids)
        self._size = int(size)
        self._max_steps = np.asarray(self._vec.max_steps)
        self._seeds = np.zeros(self.num_envs, np.int64)
        self._inits = np.zeros(self.num_envs, np.int64)
        first = self._run([("start", 0, 0, 0)] * self.num_envs)[0][0]
        self.single_observation_space = _space(first)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._t = np.zeros(self.num_envs, np.int64)
        self._done = np.zeros(self.num_envs, bool)

    def _run(self, commands):
        replies = self._vec.run(commands)
        return [None if r is None else _observation(r[0], self._size) for r in replies], np.array([r is not None and r[1] for r in replies])

    def _start(self, i):
        return ("start", int(self._inits[i]), int(self._seeds[i]), 0)

    @staticmethod
    def _stack(observations):
        return {k: np.stack([o[k] for o in observations]) for k in observations[0]}

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._seeds = np.asarray(seed, np.int64) if np.ndim(seed) else seed + np.arange(self.num_envs)
        init = (options or {}).get("init_state_id", 0)
        self._inits = np.asarray(init, np.int64) if np.ndim(init) else init + np.arange(self.num_envs)
        observations, _ = self._run([self._start(i) for i in range(self.num_envs)])
        self._t[:] = 0
        self._done[:] = False
        return self._stack(observations), {"instruction": np.array(self._vec.instructions)}

    def step(self, actions):
        actions = np.asarray(actions, np.float64)
        commands = [self._start(i) if self._done[i] else ("step", [float(a) for a in actions[i]]) for i in range(self.num_envs)]
        observations, success = self._run(commands)
        restarted = self._done.copy()
        self._t = np.where(restarted, 0, self._t + 1)
        terminated = success & ~restarted
        truncated = ~terminated & ~restarted & (self._t >= self._max_steps)
        self._done = terminated | truncated
        reward = terminated.astype(np.float64)
        return self._stack(observations), reward, terminated, truncated, {"success": terminated}

    def close_extras(self, **kwargs):
        self._vec.close()
