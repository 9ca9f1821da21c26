"""LIBERO-PRO 2.0's own perturbation runtime on one released instance, its events recorded, to set
beside libero-integral's (`rollout --trace`'s last line). Its runtime is on no registry, so this
runs only where its checkout and the Python environment its README describes (robosuite 1.4,
MuJoCo) are installed; CI never runs it.

The actions replayed are a `rollout --trace` file's (every line with an `action`), so both
simulators see the same commands; where the trajectories part (the physics differ in the last
bits), event steps may too, and the states they start from say by how much.

    libero-integral rollout --task pro2/libero_goal/D01/put_the_bowl_on_the_plate \\
        --policy scripted --steps 300 --trace ours.jsonl
    python tools/pro2_reference.py --root ~/LIBERO-Pro2.0 \\
        --bddl assets/bddl/libero-pro2.0-1680-v1/libero_goal/D01__put_the_bowl_on_the_plate.bddl \\
        --init-file ~/.cache/libero-integral/as_libero/init_files/libero_goal/put_the_bowl_on_the_plate.pruned_init \\
        --actions ours.jsonl --out theirs.jsonl

`theirs.jsonl` has a line per step (`step`, `eef_pos`, the events new at it) and a last line
`{"perturbations": [...], "plan": {...}}` with every event its runtime logged and the execution
plan it resolved (`get_perturbation_plan`).
"""
import argparse
import json
import pathlib
import pickle
import sys
import zipfile

import numpy as np

SETTLING_STEPS = 10  # the manifest's reset_stabilization_steps


def init_state(path, index):
    """One row of a LIBERO init file: a torch.save zip of a pickled NumPy array, or a .npy."""
    if path.suffix == ".npy":
        return np.load(path)[index]
    with zipfile.ZipFile(path) as z:
        name = next(n for n in z.namelist() if n.endswith("data.pkl"))
        return pickle.loads(z.read(name))[index]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", type=pathlib.Path, required=True, help="the LIBERO-Pro2.0 checkout")
    ap.add_argument("--bddl", required=True, help="an instance's BDDL, relative to the checkout or absolute")
    ap.add_argument("--actions", type=pathlib.Path, required=True, help="a rollout --trace file")
    ap.add_argument("--init-file", type=pathlib.Path, help="the base task's init states (else a sampled reset)")
    ap.add_argument("--init", type=int, default=0, help="which init state")
    ap.add_argument("--seed", type=int, default=0, help="the perturbation runtime's seed")
    ap.add_argument("--out", type=pathlib.Path, required=True)
    args = ap.parse_args()

    sys.path.insert(0, str(args.root / "simulator-source"))
    from libero.libero.envs import OffScreenRenderEnv  # its own, from the checkout

    bddl = pathlib.Path(args.bddl)
    if not bddl.is_absolute():
        bddl = args.root / bddl
    actions = [json.loads(line)["action"] for line in args.actions.read_text().splitlines() if '"action"' in line]
    if not actions:
        sys.exit(f"{args.actions}: no line with an action; write one with `libero-integral rollout --trace`")

    env = OffScreenRenderEnv(bddl_file_name=str(bddl), camera_heights=128, camera_widths=128)
    env.seed(args.seed)
    env.set_perturbation_seed(args.seed)
    env.reset()
    if args.init_file:
        env.set_init_state(init_state(args.init_file, args.init))
    for _ in range(SETTLING_STEPS):
        env.step([0.0] * 6 + [-1.0])
    env.begin_perturbation_rollout()
    seen, events = 0, []
    with args.out.open("w") as out:
        for step, action in enumerate(actions):
            _, _, done, info = env.step(np.asarray(action, dtype=np.float64))
            events = info["perturbation"]["events"]
            eef = env.sim.data.site_xpos[env.robots[0].eef_site_id].tolist()
            out.write(json.dumps({"step": step, "eef_pos": eef, "events": events[seen:]}) + "\n")
            seen = len(events)
            if done:
                break
        out.write(json.dumps({"perturbations": events, "plan": env.get_perturbation_plan()}) + "\n")
    env.close()


if __name__ == "__main__":
    main()
