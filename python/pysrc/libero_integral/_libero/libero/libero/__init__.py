"""LIBERO's `libero.libero`: `get_libero_path` and the `benchmark` and `envs` modules, on
libero-integral (`libero_integral._libero_paths` says what each name resolves to)."""
from libero_integral._libero_paths import libero_path as get_libero_path

__all__ = ["get_libero_path"]
