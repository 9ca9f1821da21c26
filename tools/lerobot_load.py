"""LeRobot's own `LeRobotDataset` reads a `collect` dataset: the same actions, states and frames
as independent readers (pyarrow, PyAV: `tests/python/read_dataset.py`).

Needs a venv with LeRobot (it pulls in torch, about 8 GB, so it is not part of the test suite):
    python3 -m venv /tmp/lerobot && /tmp/lerobot/bin/pip install lerobot==0.4.4   # v3.0
    python3 -m venv /tmp/lerobot-0.3 && /tmp/lerobot-0.3/bin/pip install lerobot==0.3.3   # v2.1
    HF_HUB_OFFLINE=1 /tmp/lerobot/bin/python tools/lerobot_load.py DATASET_DIR [pyav]
docs/src/training-data.md quotes its output.
"""
import os
import sys
from importlib.metadata import version

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "python"))
from read_dataset import psnr, read  # noqa: E402


def main(root, backend):
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError:  # LeRobot 0.1 (the version openpi pins) keeps it under `common`
        from lerobot.common.datasets.lerobot_dataset import LeRobotDataset

    info, data, episodes, decoded = read(root)
    features = info["features"]
    videos = [k for k, f in features.items() if f["dtype"] == "video"]
    numeric = [k for k, f in features.items() if f["dtype"] == "float32" and f["shape"] != [1]]
    ds = LeRobotDataset("local/libero-integral", root=root, **({"video_backend": backend} if backend else {}))
    assert len(ds) == len(data) and ds.num_episodes == len(episodes), (len(ds), ds.num_episodes)
    worst, exact = 100.0, 0
    for i in range(len(ds)):
        item = ds[i]
        row = data.iloc[i]
        for k in numeric:
            mine, theirs = np.asarray(row[k], dtype=np.float32), item[k].numpy()
            assert np.array_equal(mine, theirs, equal_nan=True), (i, k, mine, theirs)
        assert item["task"] == episodes.iloc[int(row["episode_index"])]["tasks"][0]
        for k in videos:
            theirs = (item[k].permute(1, 2, 0).numpy() * 255.0).round().astype(np.uint8)
            mine = decoded[(k, int(row["episode_index"]))][int(row["frame_index"])]
            p = psnr(mine, theirs)
            worst, exact = min(worst, p), exact + (p == 100.0)
    print(f"lerobot {version('lerobot')} (torch {version('torch')}, video backend {ds.video_backend}): LeRobotDataset read {len(ds)} frames of {ds.num_episodes} episodes ({info['codebase_version']})")
    print(f"  {', '.join(numeric)}: equal to pyarrow's, every frame")
    print(f"  {', '.join(videos)}: {exact} of {len(ds) * len(videos)} frames equal to PyAV's, worst PSNR {worst:.1f} dB")
    stats = ds.meta.stats
    print(f"  meta stats for {len(stats)} features; {numeric[0]} mean {np.round(stats[numeric[0]]['mean'], 3).tolist()}")


if __name__ == "__main__":
    # A second argument picks LeRobot's video backend: `pyav`, or its default (torchcodec, which
    # needs FFmpeg's shared libraries on the system: Debian's `ffmpeg` package).
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)
