"""How LIBERO names this simulator's tasks: its benchmark suites, `get_libero_path`'s folders, and
the BDDL paths scripts build from them (`get_libero_path("bddl_files")` / problem folder / file),
resolved back to task ids. What `libero_integral.as_libero`'s `libero.libero` serves.

Which benchmark a script sees is the launcher's choice (`LIBERO_INTEGRAL_BENCHMARK`): `libero`
(LIBERO's five suites and LIBERO-PRO's, whose names differ) or `plus` (LIBERO-Plus's, which reuse
LIBERO's suite names for its 10,030 variants, as LIBERO-Plus installed in LIBERO's place does).
`LIBERO_INTEGRAL_TASKS=0,3` keeps only those task indices of every suite (to run one task of a
script that loops over a whole suite).
"""
import os
import pathlib
import pickle
import zipfile
from functools import lru_cache

import numpy as np

from . import _native

BENCHMARK_ENV = "LIBERO_INTEGRAL_BENCHMARK"
TASKS_ENV = "LIBERO_INTEGRAL_TASKS"
BENCHMARKS = ("libero", "plus")
LIBERO_SUITES = ("libero_spatial", "libero_object", "libero_goal", "libero_90", "libero_10")
# LIBERO-Plus's suites with variants; its libero_90 is LIBERO's.
PLUS_SUITES = ("libero_spatial", "libero_object", "libero_goal", "libero_10")


def benchmark():
    name = os.environ.get(BENCHMARK_ENV, "libero")
    if name not in BENCHMARKS:
        raise ValueError(f"{BENCHMARK_ENV}={name!r}: expected one of {', '.join(BENCHMARKS)}")
    return name


def kept_indices(n):
    """The task indices a suite of `n` tasks keeps (all, unless `LIBERO_INTEGRAL_TASKS` says)."""
    spec = os.environ.get(TASKS_ENV, "").strip()
    if not spec:
        return list(range(n))
    try:
        wanted = [int(w) for w in spec.split(",") if w.strip()]
    except ValueError:
        raise ValueError(f"{TASKS_ENV}={spec!r}: expected task indices such as 0,3") from None
    return [i for i in wanted if 0 <= i < n]


@lru_cache(maxsize=None)
def data_root():
    return pathlib.Path(_native.data_root())


def face_root():
    """This face's own files, in libero-integral's cache (as `scripts/test.sh` finds it)."""
    cache = os.environ.get("LIBERO_INTEGRAL_CACHE") or os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "libero-integral")
    return pathlib.Path(cache) / "as_libero"


def libero_path(key):
    """LIBERO's `get_libero_path`: folders of the data root as LIBERO's config names them, but
    `init_states`, which holds LIBERO's `.pruned_init` files of the suites made so far (scripts
    such as LeRobot's `LiberoEnv` `torch.load` them themselves)."""
    root = data_root()
    paths = {
        "benchmark_root": root,
        "bddl_files": root / ("liberoplus/bddl_files" if benchmark() == "plus" else "bddl_files"),
        "init_states": face_root() / "init_files",
        "assets": root / "assets",
        "datasets": root.parent / "datasets",
    }
    if key not in paths:
        raise KeyError(f"get_libero_path: unknown key {key!r} (LIBERO's keys: {', '.join(paths)})")
    return str(paths[key])


def suite_names():
    """The benchmark's suite names, in LIBERO's order, then LIBERO-PRO's."""
    if benchmark() == "plus":
        return list(PLUS_SUITES) + ["libero_90"]
    pro = [t.split("/")[0] for t in _native.task_ids("pro")]
    return list(LIBERO_SUITES) + list(dict.fromkeys(pro))


def _selector(suite):
    if benchmark() == "plus" and suite in PLUS_SUITES:
        return f"plus:{suite}"
    return suite


@lru_cache(maxsize=None)
def suite_tasks(bench, suite):
    """`(task_id, name, language, init_file)` of a suite's tasks, in its order (the cache is per
    benchmark; `init_file` relative to the data root)."""
    return [(task_id, task_id.rsplit("/", 1)[1], language, init) for task_id, language, init in _native.libero_tasks(_selector(suite))]


def write_init_file(task_id, init_file):
    """LIBERO's `.pruned_init` of a task under `get_libero_path("init_states")`, where LIBERO keeps
    it (`<suite>/<name>.pruned_init`; LIBERO-Plus's layouts under `libero_newobj/`), written once.
    The data root keeps LIBERO's states as NPZ; this writes them in `torch.save`'s layout for a
    NumPy array, which LIBERO's files are: an uncompressed zip of `archive/data.pkl` (the array's
    pickle, protocol 2), `archive/byteorder` and `archive/version`."""
    out_root = face_root() / "init_files"
    rel = pathlib.PurePosixPath(init_file)
    if rel.parts[:3] == ("liberoplus", "init_files", "libero_newobj"):
        # LIBERO-Plus's own torch files: the folder is linked, not copied.
        link = out_root / "libero_newobj"
        if not link.exists():
            out_root.mkdir(parents=True, exist_ok=True)
            tmp = out_root / f".libero_newobj.{os.getpid()}"
            tmp.symlink_to(data_root() / "liberoplus/init_files/libero_newobj")
            os.replace(tmp, link)
        return
    if rel.parts[0] != "init_files" or not rel.name.endswith(".pruned_init.npz"):
        return
    out = out_root.joinpath(*rel.parts[1:]).with_suffix("")
    if out.exists():
        return
    out.parent.mkdir(parents=True, exist_ok=True)
    states = np.asarray(_native.init_states(task_id), dtype=np.float64)
    tmp = out.with_name(f".{out.name}.{os.getpid()}")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as z:
        z.writestr("archive/data.pkl", pickle.dumps(states, protocol=2))
        z.writestr("archive/byteorder", "little")
        z.writestr("archive/version", "3\n")
    os.replace(tmp, out)


def task_of_bddl(bddl_file_name):
    """The task id of a BDDL path as LIBERO scripts build it: `<problem folder>/<name>.bddl`."""
    path = pathlib.Path(os.fspath(bddl_file_name))
    if path.suffix != ".bddl":
        raise ValueError(f"bddl_file_name {str(path)!r}: expected a .bddl file, as get_libero_path('bddl_files') / problem_folder / bddl_file gives")
    folder, name = path.parent.name, path.stem
    candidates = ([f"plus/{folder}/{name}"] if benchmark() == "plus" and folder in PLUS_SUITES else []) + [f"{folder}/{name}"]
    for task_id in candidates:
        if _known(task_id):
            return task_id
    raise ValueError(
        f"bddl_file_name {str(path)!r} is not one of this simulator's tasks ({' or '.join(candidates)}); "
        "`libero-integral tasks --suite all` lists them"
        + ("" if benchmark() == "plus" or folder not in PLUS_SUITES else " (LIBERO-Plus's: run the launcher with --plus)")
    )


def _known(task_id):
    suite = task_id.rsplit("/", 1)[0]
    return task_id in _ids(suite.replace("plus/", "plus:", 1))


@lru_cache(maxsize=None)
def _ids(selector):
    try:
        return frozenset(_native.task_ids(selector))
    except ValueError:  # not a suite
        return frozenset()
