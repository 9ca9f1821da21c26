"""libero-integral from Python: LIBERO, LIBERO-PRO, LIBERO-Plus and LIBERO-INTEGRAL tasks on
libero-integral's Rust simulator, behind LIBERO's own `OffScreenRenderEnv` and a Gymnasium
environment.

    from libero_integral import OffScreenRenderEnv      # openpi / OpenVLA-style loops
    env = OffScreenRenderEnv(task_id="libero_goal/put_the_bowl_on_the_plate", camera_heights=256, camera_widths=256)

    import libero_integral                              # Gymnasium
    env = libero_integral.make("integral/swap-alphabet-soup-basket", size=256)

    envs = libero_integral.LiberoVectorEnv([task] * 4, size=128)   # 4 environments on Rust threads

Task ids are the command line's (`libero-integral tasks --suite ...`).
"""
from ._env import LiberoEnv, LiberoVectorEnv, OffScreenRenderEnv, eval_stream, init_states, make, task_ids

__all__ = ["LiberoEnv", "LiberoVectorEnv", "OffScreenRenderEnv", "eval_stream", "init_states", "make", "task_ids"]
