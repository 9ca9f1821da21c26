"""LIBERO's API as `python -m libero_integral.as_libero` serves it, checked call by call against
what LIBERO (and, with `plus`, LIBERO-Plus) returns. Run by tests/python.rs through the launcher:

    python -m libero_integral.as_libero [--plus] tests/python/libero_face.py libero|plus
"""
import os
import pathlib
import pickle
import sys
import zipfile

import numpy as np
from libero.libero import benchmark, get_libero_path
from libero.libero.envs import OffScreenRenderEnv


def raises(call, *words):
    try:
        call()
    except ValueError as e:
        message = str(e)
        assert all(w in message for w in words) and "\n" not in message, message
        return message
    raise AssertionError(f"no ValueError: {words}")


def torch_file(path):
    """A `.pruned_init` read as torch.load reads one: the zip's data.pkl."""
    with zipfile.ZipFile(path) as z:
        assert all(i.compress_type == zipfile.ZIP_STORED for i in z.infolist()), "torch reads stored entries"
        name = next(n for n in z.namelist() if n.endswith("/data.pkl"))
        return pickle.loads(z.read(name))


def libero():
    suites = benchmark.get_benchmark_dict()
    for name in ("libero_spatial", "libero_object", "libero_goal", "libero_90", "libero_10", "libero_goal_swap", "libero_10_lan"):
        assert name in suites, name
    assert benchmark.get_benchmark("LIBERO_GOAL") is suites["libero_goal"]
    suite = suites["libero_goal"]()
    assert suite.n_tasks == suite.get_num_tasks() == 10
    task = suite.get_task(2)
    assert task.name == "put_the_wine_bottle_on_top_of_the_cabinet" == suite.get_task_names()[2]
    assert task.language == "put the wine bottle on top of the cabinet", task.language
    assert (task.problem, task.problem_folder, task.bddl_file, task.init_states_file) == (
        "Libero", "libero_goal", f"{task.name}.bddl", f"{task.name}.pruned_init")
    assert suites["libero_90"]().get_task(0).language.startswith("close the top drawer"), "LIBERO-100 names drop the scene"
    path = pathlib.Path(get_libero_path("bddl_files")) / task.problem_folder / task.bddl_file
    assert path.is_file() and str(path) == suite.get_task_bddl_file_path(2)
    states = suite.get_task_init_states(2)
    assert isinstance(states, np.ndarray) and states.dtype == np.float64 and states.shape[0] == 50
    # The file LIBERO keeps them in, which LeRobot's LiberoEnv torch.loads itself.
    on_disk = pathlib.Path(get_libero_path("init_states")) / task.problem_folder / task.init_states_file
    assert np.array_equal(torch_file(on_disk), states)
    for key in ("benchmark_root", "bddl_files", "init_states", "assets", "datasets"):
        assert get_libero_path(key)
    raises(lambda: suites["libero_goal"](task_order_index=3), "task_order_index=3")

    # LIBERO's construction: a pathlib.Path or a str, LIBERO's keyword arguments.
    env = OffScreenRenderEnv(bddl_file_name=path, camera_heights=64, camera_widths=64, control_freq=20, hard_reset=True)
    assert env.language_instruction == task.language
    env.seed(7)
    env.reset()
    obs = env.set_init_state(states[0])
    assert obs["agentview_image"].shape == (64, 64, 3) and obs["robot0_eef_pos"].shape == (3,)
    obs, reward, done, info = env.step([0.0] * 6 + [-1.0])
    assert isinstance(obs, dict) and reward == 0.0 and done is False and info == {}
    # What LeRobot's LiberoEnv reads besides the observation.
    assert env.env._get_observations() is obs
    mat = env.robots[0].controller.ee_ori_mat
    assert mat.shape == (3, 3) and np.abs(mat @ mat.T - np.eye(3)).max() < 1e-9
    env.robots[0].controller.use_delta = True
    raises(lambda: setattr(env.robots[0].controller, "use_delta", False), "use_delta=False")
    env.close()
    env = OffScreenRenderEnv(bddl_file_name=str(path), camera_heights=64, camera_widths=64)
    assert env.task_id == "libero_goal/put_the_wine_bottle_on_top_of_the_cabinet"

    raises(lambda: OffScreenRenderEnv(bddl_file_name=path, control_freq=10), "control_freq=10", "20")
    raises(lambda: OffScreenRenderEnv(bddl_file_name=path, robots=["Sawyer"]), "robots=['Sawyer']")
    raises(lambda: OffScreenRenderEnv(bddl_file_name=path, colour="red"), "unknown argument colour=")
    raises(lambda: OffScreenRenderEnv(bddl_file_name=path.with_name("nope.bddl")), "libero_goal/nope", "libero-integral tasks")
    print("LIBERO's benchmark, paths and OffScreenRenderEnv")


def plus():
    suites = benchmark.get_benchmark_dict()
    sizes = {name: suites[name]().n_tasks for name in ("libero_spatial", "libero_object", "libero_goal", "libero_10")}
    assert sizes == {"libero_spatial": 2402, "libero_object": 2518, "libero_goal": 2591, "libero_10": 2519}, sizes
    assert suites["libero_90"]().n_tasks == 90
    suite = suites["libero_goal"]()
    i = next(i for i, n in enumerate(suite.get_task_names()) if "_view_" in n and "_noise_" not in n)
    task = suite.get_task(i)
    path = pathlib.Path(get_libero_path("bddl_files")) / task.problem_folder / task.bddl_file
    env = OffScreenRenderEnv(bddl_file_name=path, camera_heights=64, camera_widths=64)
    assert env.task_id == f"plus/libero_goal/{task.name}"
    assert env.language_instruction == task.language and "view" not in task.language
    states = suite.get_task_init_states(i)
    env.seed(0)
    env.reset()
    obs = env.set_init_state(states[0])
    assert obs["agentview_image"].shape == (64, 64, 3)
    print(f"LIBERO-Plus's benchmark: {sum(sizes.values())} variants; {task.name} runs")


if __name__ == "__main__":
    assert os.environ.get("LIBERO_INTEGRAL_BENCHMARK") == sys.argv[1]
    {"libero": libero, "plus": plus}[sys.argv[1]]()
