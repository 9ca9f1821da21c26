"""LIBERO's `libero.libero.benchmark` on libero-integral: `get_benchmark_dict`, `get_benchmark`,
the suite classes (`get_task`, `get_task_names`, `get_task_init_states`, `n_tasks`, ...) and the
`Task` tuple, for LIBERO's and LIBERO-PRO's suites, or LIBERO-Plus's under `as_libero --plus`.

`task.language` is LIBERO's (`grab_language_from_filename`; a LIBERO-Plus language variant's from
its BDDL), what `eval --policy ...?prompt=libero` sends. Only LIBERO's default task order
(`task_order_index=0`) is built.
"""
import abc
from typing import NamedTuple

from libero_integral import _libero_paths as _paths
from libero_integral import init_states as _init_states
from libero.libero import get_libero_path


class Task(NamedTuple):
    name: str
    language: str
    problem: str
    problem_folder: str
    bddl_file: str
    init_states_file: str


BENCHMARK_MAPPING = {}


def register_benchmark(target_class):
    """As LIBERO's: the mapping is keyed by the lower-cased class name."""
    BENCHMARK_MAPPING[target_class.__name__.lower()] = target_class
    return target_class


def get_benchmark_dict(help=False):
    if help:
        print("Available benchmarks:")
        for name in BENCHMARK_MAPPING:
            print(f"\t{name}")
    return BENCHMARK_MAPPING


def get_benchmark(benchmark_name):
    return BENCHMARK_MAPPING[benchmark_name.lower()]


class Benchmark(abc.ABC):
    """A suite of tasks, as LIBERO's `Benchmark`; subclasses set `name`."""

    name = None

    def __init__(self, task_order_index=0):
        if task_order_index != 0:
            raise ValueError(f"task_order_index={task_order_index}: only LIBERO's default task order (0) is built here")
        self.task_embs = None
        self.task_order_index = task_order_index
        self._make_benchmark()

    def _make_benchmark(self):
        rows = _paths.suite_tasks(_paths.benchmark(), self.name)
        rows = [rows[i] for i in _paths.kept_indices(len(rows))]
        self._task_ids = [task_id for task_id, _, _, _ in rows]
        for task_id, _, _, init_file in rows:
            _paths.write_init_file(task_id, init_file)
        self.tasks = [
            Task(name=name, language=language, problem="Libero", problem_folder=self.name, bddl_file=f"{name}.bddl", init_states_file=f"{name}.pruned_init")
            for _, name, language, _ in rows
        ]
        self.n_tasks = len(self.tasks)

    def get_num_tasks(self):
        return self.n_tasks

    def get_task_names(self):
        return [task.name for task in self.tasks]

    def get_task_problems(self):
        return [task.problem for task in self.tasks]

    def get_task_bddl_files(self):
        return [task.bddl_file for task in self.tasks]

    def get_task_bddl_file_path(self, i):
        return f"{get_libero_path('bddl_files')}/{self.tasks[i].problem_folder}/{self.tasks[i].bddl_file}"

    def get_task_demonstration(self, i):
        assert 0 <= i < self.n_tasks, f"[error] task number {i} is outer of range {self.n_tasks}"
        return f"{self.tasks[i].problem_folder}/{self.tasks[i].name}_demo.hdf5"

    def get_task(self, i):
        return self.tasks[i]

    def get_task_emb(self, i):
        return self.task_embs[i]

    def get_task_init_states(self, i):
        """The task's stored init states, a NumPy array (N, 1 + nq + nv), as LIBERO's `torch.load` gives."""
        return _init_states(self._task_ids[i])

    def set_task_embs(self, task_embs):
        self.task_embs = task_embs


def _suite_class(suite):
    cls = type(suite.upper().replace(".", "_"), (Benchmark,), {"name": suite, "__doc__": f"The {suite} suite."})
    BENCHMARK_MAPPING[suite] = cls
    return cls


for _suite in _paths.suite_names():
    _suite_class(_suite)
