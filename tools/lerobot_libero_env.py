"""LeRobot's own `LiberoEnv` (`lerobot/envs/libero.py`, LeRobot 0.6.1) on libero-integral's LIBERO
face: made for a task, reset (its dummy steps), stepped, every observation checked against its
own observation space, and `render` called. docs/src/python.md quotes its output.

With LeRobot installed (it needs Python >= 3.12 and torch, about 8 GB):
    python -m libero_integral.as_libero tools/lerobot_libero_env.py [--suite libero_goal] [--task 0] [--steps 20]
    python -m libero_integral.as_libero --plus tools/lerobot_libero_env.py --plus --task 1000      # LIBERO-Plus

Without it (on Python 3.11, say), LeRobot's module from its wheel, with its two imports of other
LeRobot modules and torch stood in for (torch only `torch.load`s LIBERO's init files, zips of a
pickled NumPy array, which the stand-in reads as torch does):
    pip download --no-deps --python-version 3.12 --only-binary=:all: lerobot==0.6.1 -d /tmp/lr
    python -m libero_integral.as_libero tools/lerobot_libero_env.py --wheel /tmp/lr/lerobot-0.6.1-py3-none-any.whl
"""
import argparse
import pickle
import sys
import types
import zipfile

import numpy as np
from libero.libero import benchmark


def stand_ins():
    """torch and the LeRobot modules `lerobot/envs/libero.py` imports, as far as it uses them."""
    torch = types.ModuleType("torch")

    def load(path, weights_only=True):
        with zipfile.ZipFile(path) as z:
            return pickle.loads(z.read(next(n for n in z.namelist() if n.endswith("/data.pkl"))))

    torch.load = load
    sys.modules["torch"] = torch
    for name in ("lerobot", "lerobot.envs"):
        package = types.ModuleType(name)
        package.__path__ = []
        sys.modules[name] = package
    lerobot_types = types.ModuleType("lerobot.lerobot_types")
    lerobot_types.RobotObservation = dict
    sys.modules["lerobot.lerobot_types"] = lerobot_types
    utils = types.ModuleType("lerobot.envs.utils")
    utils.parse_camera_names = lambda names: [n.strip() for n in (names.split(",") if isinstance(names, str) else names) if n.strip()]
    utils._LazyAsyncVectorEnv = None  # vector environments are not made here
    sys.modules["lerobot.envs.utils"] = utils


def lerobot_libero(wheel):
    if wheel is None:
        from lerobot.envs import libero
        return libero
    stand_ins()
    with zipfile.ZipFile(wheel) as z:
        source = z.read("lerobot/envs/libero.py").decode()
    module = types.ModuleType("lerobot.envs.libero")
    module.__package__ = "lerobot.envs"
    module.__file__ = f"{wheel}/lerobot/envs/libero.py"
    sys.modules[module.__name__] = module
    exec(compile(source, f"{wheel}/lerobot/envs/libero.py", "exec"), module.__dict__)
    return module


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--suite", default="libero_goal")
    p.add_argument("--task", type=int, default=0)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--wheel", help="a LeRobot wheel to take lerobot/envs/libero.py from")
    p.add_argument("--plus", action="store_true", help="LeRobot's is_libero_plus=True (run the launcher with --plus)")
    args = p.parse_args()
    libero = lerobot_libero(args.wheel)
    suite = benchmark.get_benchmark_dict()[args.suite]()
    env = libero.LiberoEnv(suite, args.task, args.suite, obs_type="pixels_agent_pos", observation_width=128, observation_height=128,
                           is_libero_plus=args.plus)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs), "reset's observation is in LiberoEnv's own space"
    rng = np.random.default_rng(0)
    for _ in range(args.steps):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 7))
        assert env.observation_space.contains(obs), "step's observation is in LiberoEnv's own space"
    frame = env.render()
    keys = sorted(f"{k}.{j}" for k, v in obs.items() for j in v)
    print(f"{libero.__file__}: LiberoEnv on {args.suite} task {args.task} ({env.task_description!r}): "
          f"reset, {args.steps} steps, observations in its space ({', '.join(keys)}), render {frame.shape}, info {sorted(info)}")
    env.close()


if __name__ == "__main__":
    main()
