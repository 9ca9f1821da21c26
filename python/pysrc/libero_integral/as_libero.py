"""Runs a LIBERO evaluation script unchanged on libero-integral:

    python -m libero_integral.as_libero [--plus] [--tasks I,J] SCRIPT [ARGS...]
    python -m libero_integral.as_libero [--plus] [--tasks I,J] -m MODULE [ARGS...]

`libero.libero` (`benchmark`, `get_libero_path`, `envs.OffScreenRenderEnv`) resolves to this
simulator for the script and the Python processes it starts, by putting libero-integral's LIBERO
face first on their module path. Nothing is installed under the name `libero`, so a real LIBERO
in the same environment is untouched outside the launcher.

  --plus       LIBERO-Plus's benchmark: its suites (libero_spatial, ...) hold its 10,030
               variants, as LIBERO-Plus installed in LIBERO's place gives them.
  --tasks I,J  keep only task indices I, J of every suite (a script that loops over a whole
               suite then runs just those).
"""
import os
import runpy
import sys

from . import _libero_paths

FACE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_libero")
USAGE = "usage: python -m libero_integral.as_libero [--plus] [--tasks I,J] SCRIPT [ARGS...] | -m MODULE [ARGS...]"


def _fail(message):
    print(f"as_libero: {message}\n{USAGE}", file=sys.stderr)
    return 2


def main(argv):
    benchmark, tasks, module = "libero", None, None
    while argv and argv[0].startswith("-"):
        option = argv.pop(0)
        if option == "--":
            break
        if option in ("-h", "--help"):
            print(__doc__.strip())
            return 0
        if option == "--plus":
            benchmark = "plus"
        elif option == "--tasks" or option.startswith("--tasks="):
            tasks = option.split("=", 1)[1] if "=" in option else (argv.pop(0) if argv else None)
            if not tasks or not all(w.strip().isdigit() for w in tasks.split(",")):
                return _fail(f"--tasks takes task indices such as 0,3, not {tasks!r}")
        elif option == "-m":
            if not argv:
                return _fail("-m needs a module name")
            module = argv[0]
            break
        else:
            return _fail(f"unknown option {option}")
    if not argv:
        return _fail("no script to run")
    if module is None and not os.path.isfile(argv[0]):
        return _fail(f"no script {argv[0]!r}")
    os.environ[_libero_paths.BENCHMARK_ENV] = benchmark
    if tasks:
        os.environ[_libero_paths.TASKS_ENV] = tasks
    else:
        os.environ.pop(_libero_paths.TASKS_ENV, None)
    # Children (multiprocessing's spawn, subprocesses) see the face too.
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (FACE, os.environ.get("PYTHONPATH")) if p)
    sys.path.insert(0, FACE)
    sys.argv = list(argv)
    if module is not None:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    else:
        # As `python SCRIPT` does: the script's folder first on the path.
        sys.path.insert(0, os.path.dirname(os.path.abspath(argv[0])))
        runpy.run_path(argv[0], run_name="__main__")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
