"""Run by tests/python.rs in the venv with the wheel, pyarrow, pandas and PyAV.

argv: DATASET_DIR
Reads a `collect` dataset with readers independent of the writer:
- every parquet file with pyarrow, `meta/tasks.parquet` with pandas (its index is the task);
- every video with PyAV: codec, size, frame count per file as meta/episodes says;
- `meta/info.json` and the episodes' columns against LeRobot v3.0's field list;
- the first episode simulated again with the libero_integral wheel from its recorded identity
  (task, seed, episode, init index) and recorded actions: every decoded frame within 35 dB PSNR
  of the frame rendered for the same step.
"""
import glob
import json
import os
import sys

import av
import numpy as np
import pandas as pd
import pyarrow.parquet as pq

import libero_integral

# LeRobot 0.4.4's `create_empty_dataset_info` and `DEFAULT_FEATURES`.
INFO_FIELDS = {"codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits", "data_path", "video_path", "features"}
DEFAULT_FEATURES = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64", "index": "int64", "task_index": "int64"}
# Columns LeRobot's v3.0 writer puts in meta/episodes (`save_episode`, `_save_episode_data`, `_save_episode_video`).
EPISODE_COLUMNS = {"episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index", "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index"}


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 100.0 if mse == 0 else 10 * np.log10(255.0**2 / mse)


def main(root):
    info = json.load(open(os.path.join(root, "meta/info.json")))
    assert INFO_FIELDS <= set(info), INFO_FIELDS - set(info)
    assert info["codebase_version"] == "v3.0"
    features = info["features"]
    for name, dtype in DEFAULT_FEATURES.items():
        assert features[name]["dtype"] == dtype and features[name]["shape"] == [1], name
    videos = [k for k, f in features.items() if f["dtype"] == "video"]
    assert len(videos) == 2
    fps = info["fps"]

    frames = []
    for path in sorted(glob.glob(os.path.join(root, "data/*/*.parquet"))):
        t = pq.read_table(path)
        for name, f in features.items():
            if f["dtype"] == "video":
                assert name not in t.column_names
                continue
            col = t.column(name)
            if f["shape"] != [1]:
                assert col.type.list_size == f["shape"][0], (name, col.type)
        frames.append(t.to_pandas())
    data = pd.concat(frames, ignore_index=True)
    assert len(data) == info["total_frames"]
    assert (data["index"].to_numpy() == np.arange(len(data))).all()

    episodes = pd.concat([pq.read_table(p).to_pandas() for p in sorted(glob.glob(os.path.join(root, "meta/episodes/*/*.parquet")))], ignore_index=True)
    assert len(episodes) == info["total_episodes"]
    required = EPISODE_COLUMNS | {f"videos/{k}/{c}" for k in videos for c in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")}
    assert required <= set(episodes.columns), required - set(episodes.columns)
    tasks = pd.read_parquet(os.path.join(root, "meta/tasks.parquet"))
    assert len(tasks) == info["total_tasks"] and list(tasks["task_index"]) == list(range(len(tasks)))
    stats = json.load(open(os.path.join(root, "meta/stats.json")))
    for name in features:
        assert name in stats, name
        assert all(np.isfinite(np.asarray(stats[name][k], dtype=float)).all() for k in ("min", "max", "mean", "std")), name

    # Every video file: frames as many as its episodes say.
    decoded = {}
    for key in videos:
        for path in sorted(glob.glob(os.path.join(root, f"videos/{key}/*/*.mp4"))):
            chunk, file = int(path.split("chunk-")[1][:3]), int(path.split("file-")[1][:3])
            with av.open(path) as c:
                s = c.streams.video[0]
                assert s.codec_context.name == "h264" and s.width == features[key]["shape"][1] and s.height == features[key]["shape"][0]
                images = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
            mine = episodes[(episodes[f"videos/{key}/chunk_index"] == chunk) & (episodes[f"videos/{key}/file_index"] == file)]
            assert len(images) == int(mine["length"].sum()), (path, len(images))
            decoded[(key, chunk, file)] = images
    print(f"read {info['total_episodes']} episodes, {info['total_frames']} frames: parquet, tasks, stats and {len(decoded)} video files")

    # The first episode simulated again from its identity and actions.
    ep = episodes.iloc[0]
    task, seed, episode, init = ep["libero/task"], int(ep["libero/seed"]), int(ep["libero/episode"]), int(ep["libero/init_index"])
    size = features[videos[0]]["shape"][0]
    action_key = "actions" if "actions" in features else "action"
    rows = data[data["episode_index"] == ep["episode_index"]]
    env = libero_integral.make(task, size=size)
    obs, _ = env.reset(seed=libero_integral.eval_stream(task, seed, episode), options={"init_state_id": init})
    for _ in range(10):
        obs, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, -1.0]))
    worst = 100.0
    for t, action in enumerate(rows[action_key]):
        for key, cam in zip(videos, ("agentview_image", "robot0_eye_in_hand_image")):
            start = int(round(float(ep[f"videos/{key}/from_timestamp"]) * fps))
            frame = decoded[(key, int(ep[f"videos/{key}/chunk_index"]), int(ep[f"videos/{key}/file_index"]))][start + t]
            # Stored as openpi stores LIBERO's images: MuJoCo's render turned by 180°.
            worst = min(worst, psnr(frame, obs[cam][::-1, ::-1]))
        obs, *_ = env.step(np.asarray(action, dtype=np.float64))
    assert worst >= 35.0, worst
    print(f"episode 0 simulated again: {len(rows)} frames, worst PSNR {worst:.1f} dB")


if __name__ == "__main__":
    main(sys.argv[1])
