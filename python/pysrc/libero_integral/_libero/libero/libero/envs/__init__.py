"""LIBERO's `libero.libero.envs`: `OffScreenRenderEnv` (from `bddl_file_name=`, with LIBERO's
keyword arguments), libero-integral's."""
from libero_integral._env import OffScreenRenderEnv

__all__ = ["OffScreenRenderEnv"]
