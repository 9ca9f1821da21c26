"""A LeRobot EnvHub file: put it in a Hugging Face Hub repository as `env.py`, and LeRobot builds
libero-integral's environments with

    from lerobot.envs.factory import make_env
    envs = make_env("USER/REPO", n_envs=2, trust_remote_code=True)   # {suite: {task_index: VectorEnv}}

or, without the Hub, `from libero_integral.lerobot import make_env` directly. Needs
`pip install libero-integral` (this repository's `python/`) next to LeRobot.

The suite, image size and step cap below are the ones to edit; any suite of
`libero-integral tasks` works (`libero_10`, `integral`, `plus:camera,level=5`, ...).
"""
from libero_integral import lerobot

SUITE = "libero_10"
SIZE = 256


def make_env(n_envs=1, use_async_envs=False, cfg=None):
    return lerobot.make_env(n_envs=n_envs, use_async_envs=use_async_envs, cfg=cfg, suite=SUITE, size=SIZE)
