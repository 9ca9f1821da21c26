"""The two faces over `_native.Env`: LIBERO's `OffScreenRenderEnv` and a `gymnasium.Env`."""
import gymnasium as gym
import numpy as np

from . import _native
from ._obs import IMAGE_KEYS, Observation, decode

# robosuite's camera names for LIBERO's, ours for theirs.
CAMERAS = {"agentview": "agentview", "robot0_eye_in_hand": "wrist", "wrist": "wrist"}


def eval_stream(task_id, seed, episode):
    """The episode stream `libero-integral eval` uses for episode `episode` of seed `seed`: give it
    to `LiberoEnv.reset(seed=...)` to replay that episode (fixture placement, noise draws).
    `OffScreenRenderEnv.seed` takes eval's seed itself, as LIBERO scripts call it."""
    return _native.eval_stream(task_id, int(seed), int(episode))


def task_ids(suite="integral"):
    """The task ids of a suite (`libero_goal`, `pro`, `plus:camera,level=5`, ...)."""
    return _native.task_ids(suite)


def init_states(task_id, suite=None):
    """A task's stored init states, shape (N, 1 + nq + nv), as LIBERO's `get_task_init_states`."""
    return np.asarray(_native.init_states(task_id, suite), dtype=np.float64)


def _observation(raw, size):
    """LIBERO's observation dictionary from a vector environment's native one (images drawn on
    its worker threads)."""
    return {key: decode(key, value, size) for key, value in raw.items()}


class OffScreenRenderEnv:
    """LIBERO's `libero.libero.envs.OffScreenRenderEnv` on this simulator: `seed`, `reset`,
    `set_init_state`, the 4-tuple `step` (reward 1.0 and `done` on success), `check_success`,
    `close`. Made from LIBERO's `bddl_file_name` (a `str` or `pathlib.Path` as
    `get_libero_path("bddl_files")` / problem folder / file gives it, see `libero_integral.as_libero`)
    or from a libero-integral `task_id`. Images are square and come as MuJoCo renders them (bottom
    row first), so openpi's `[::-1, ::-1]` still applies; each is drawn when first read
    (`libero_integral._obs`).

    Seeds: after `seed(s)`, the k-th `reset()` (k from 0) starts `eval --seeds s`'s episode k
    (its stream `eval_stream(task, s, k)`: fixture placement, noise); `set_init_state` goes on in
    the episode the last `reset` began. eval gives episode k init state k when `s × episodes` is a
    multiple of the task's 50 states (`--seeds 0`, or openpi's `env.seed(7)` with `--episodes 50`).
    """

    # LIBERO's arguments (`ControlEnv.__init__`) and the values this simulator runs: any other
    # value is refused rather than ignored.
    _LIBERO_ARGS = {
        "robots": (["Panda"], ("Panda",), "Panda"),
        "controller": ("OSC_POSE",),
        "gripper_types": ("default",),
        "initialization_noise": (None,),
        "use_camera_obs": (True,),
        "has_renderer": (False,),
        "has_offscreen_renderer": (True,),
        "render_camera": ("frontview", "agentview"),
        "render_collision_mesh": (False,),
        "render_visual_mesh": (True,),
        "control_freq": (20,),
        "camera_depths": (False,),
        "camera_segmentations": (None,),
        "renderer": ("mujoco",),
        "renderer_config": (None,),
    }
    # Say only what an offscreen evaluation environment is here anyway.
    _FREE_ARGS = {"render_gpu_device_id", "hard_reset", "ignore_done", "horizon"}

    def __init__(self, task_id=None, camera_heights=128, camera_widths=128, camera_names=("agentview", "robot0_eye_in_hand"),
                 embodiment=None, suite=None, bddl_file_name=None, **kwargs):
        if (task_id is None) == (bddl_file_name is None):
            raise ValueError("OffScreenRenderEnv takes bddl_file_name= (LIBERO's, a path get_libero_path gives) or task_id= (a libero-integral task id such as 'libero_goal/put_the_bowl_on_the_plate')")
        for key, value in kwargs.items():
            if key in self._FREE_ARGS:
                continue
            if key not in self._LIBERO_ARGS:
                raise ValueError(f"OffScreenRenderEnv: unknown argument {key}= (LIBERO's OffScreenRenderEnv has no such argument)")
            if value not in self._LIBERO_ARGS[key]:
                allowed = " or ".join(repr(v) for v in self._LIBERO_ARGS[key])
                raise ValueError(f"OffScreenRenderEnv: {key}={value!r} is not built; this simulator runs {key}={allowed} (embodiment= puts a task on another robot)")
        if camera_heights != camera_widths:
            raise ValueError(f"images are square: camera_heights {camera_heights} != camera_widths {camera_widths}")
        unknown = [c for c in camera_names if c not in CAMERAS]
        if unknown:
            raise ValueError(f"unknown camera {unknown[0]!r} (cameras: agentview, robot0_eye_in_hand)")
        if bddl_file_name is not None:
            from . import _libero_paths

            task_id = _libero_paths.task_of_bddl(bddl_file_name)
        self._env = _native.Env(task_id, int(camera_heights), [CAMERAS[c] for c in camera_names], embodiment, suite, False)
        self._size = int(camera_heights)
        self.task_id = task_id
        self.seed(0)
        self._stream = None
        self._last = None
        # LIBERO's `task.language`, what openpi's client sends: the prompt `?prompt=libero` gives.
        self.language_instruction = self._env.libero_language
        self.robots = [_Robot(self)]

    def seed(self, seed):
        # LIBERO's `seed(None)` reseeds NumPy from the OS; here it keeps the seed and the episode
        # count, so runs stay reproducible (LeRobot's LiberoEnv passes its reset's seed, often None).
        if seed is None:
            return
        self._seed = int(seed)
        self._resets = 0

    def _observe(self, raw, frame):
        self._last = Observation(raw, self._env, frame, self._size)
        return self._last

    def reset(self):
        self._stream = _native.eval_stream(self.task_id, self._seed, self._resets)
        self._resets += 1
        return self._observe(*self._env.start(init=0, seed=self._stream))

    def set_init_state(self, init_state):
        stream = self._stream if self._stream is not None else _native.eval_stream(self.task_id, self._seed, 0)
        state = [float(x) for x in np.asarray(init_state, dtype=np.float64).ravel()]
        return self._observe(*self._env.start(state=state, seed=stream))

    def step(self, action):
        raw, success, frame = self._env.step(np.asarray(action, dtype=np.float64).ravel().tolist())
        return self._observe(raw, frame), float(success), bool(success), {}

    def check_success(self):
        return self._env.check_success()

    def get_init_states(self):
        return np.asarray(self._env.init_states(), dtype=np.float64)

    @property
    def env(self):
        """robosuite's environment under LIBERO's wrapper: here the same object."""
        return self

    def _get_observations(self):
        """The last observation (robosuite's `_get_observations`, as LeRobot's `render` calls it)."""
        if self._last is None:
            raise ValueError("no observation yet: call reset() first")
        return self._last

    def close(self):
        self._env = None


class _Controller:
    """What scripts read of robosuite's OSC_POSE controller: the end effector's orientation
    matrix, and `use_delta` (this simulator's controller takes deltas, as LIBERO's does)."""

    def __init__(self, env):
        self._env = env

    @property
    def ee_ori_mat(self):
        x, y, z, w = self._env._get_observations()["robot0_eef_quat"]
        return np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])

    @property
    def use_delta(self):
        return True

    @use_delta.setter
    def use_delta(self, value):
        if not value:
            raise ValueError("absolute end-effector control (use_delta=False) is not built: LIBERO's tasks run OSC_POSE with deltas")


class _Robot:
    def __init__(self, env):
        self.controller = _Controller(env)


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
        self._observe(*self._env.start(seed=self._seed, variant=self._variant))
        self._task_info = {"instruction": self._env.instruction, "libero_language": self._env.libero_language, "max_steps": self.max_steps}
        self.observation_space = _space(self._last)
        self._t = 0

    def _observe(self, raw, frame):
        obs = Observation(raw, self._env, frame, self._size)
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
        obs = self._observe(*self._env.start(init=init, seed=self._seed, variant=self._variant))
        self._t = 0
        self._task_info = {"instruction": self._env.instruction, "libero_language": self._env.libero_language, "max_steps": self.max_steps}
        return obs, self._info(init_state_id=init)

    def step(self, action):
        raw, success, frame = self._env.step(np.asarray(action, dtype=np.float64).ravel().tolist())
        self._t += 1
        obs = self._observe(raw, frame)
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
