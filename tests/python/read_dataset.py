"""Run by tests/python.rs in the venv with the wheel, pyarrow, pandas and PyAV.

argv: DATASET_DIR
Reads a `collect` dataset, LeRobot v3.0 or v2.1, with readers independent of the writer:
- every parquet file with pyarrow, the tasks with pandas (v3.0: `meta/tasks.parquet`, its index
  the task; v2.1: `meta/tasks.jsonl`);
- every video with PyAV: codec, size, frame count per file as the episodes' metadata says;
- `meta/info.json` and the episodes' metadata against LeRobot's field list for the version
  (v3.0: 0.4.4's; v2.1: 0.3.3's, with `meta/episodes_stats.jsonl`);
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

# `create_empty_dataset_info` of LeRobot 0.4.4 (v3.0) and 0.3.3 (v2.1), and `DEFAULT_FEATURES`.
INFO_FIELDS = {
    "v3.0": {"codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits", "data_path", "video_path", "features"},
    "v2.1": {"codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "total_videos", "total_chunks", "chunks_size", "fps", "splits", "data_path", "video_path", "features"},
}
DEFAULT_FEATURES = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64", "index": "int64", "task_index": "int64"}
# Columns LeRobot's v3.0 writer puts in meta/episodes (`save_episode`, `_save_episode_data`, `_save_episode_video`).
EPISODE_COLUMNS = {"episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index", "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index"}
IDENTITY = {"libero/task", "libero/seed", "libero/episode", "libero/init_index", "libero/variant", "libero/success"}


def jsonl(path):
    return [json.loads(line) for line in open(path)]


def episodes_v30(root, videos):
    """meta/episodes, with each episode's video file and first frame per camera."""
    episodes = pd.concat([pq.read_table(p).to_pandas() for p in sorted(glob.glob(os.path.join(root, "meta/episodes/*/*.parquet")))], ignore_index=True)
    required = EPISODE_COLUMNS | IDENTITY | {f"videos/{k}/{c}" for k in videos for c in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")}
    assert required <= set(episodes.columns), required - set(episodes.columns)
    tasks = pd.read_parquet(os.path.join(root, "meta/tasks.parquet"))
    assert list(tasks["task_index"]) == list(range(len(tasks)))
    return episodes, len(tasks)


def episodes_v21(root, info, videos):
    episodes = pd.DataFrame(jsonl(os.path.join(root, "meta/episodes.jsonl")))
    assert {"episode_index", "tasks", "length"} | IDENTITY <= set(episodes.columns)
    assert list(episodes["episode_index"]) == list(range(len(episodes)))
    stats = jsonl(os.path.join(root, "meta/episodes_stats.jsonl"))
    assert [s["episode_index"] for s in stats] == list(episodes["episode_index"])
    for line, length in zip(stats, episodes["length"]):
        for name, s in line["stats"].items():
            assert set(s) == {"min", "max", "mean", "std", "count"} and s["count"] == [length], (name, s.keys())
            if "image" in name:  # LeRobot 0.3.3's `_assert_type_and_shape`
                assert np.asarray(s["mean"]).shape == (3, 1, 1), name
    tasks = jsonl(os.path.join(root, "meta/tasks.jsonl"))
    assert [t["task_index"] for t in tasks] == list(range(len(tasks)))
    assert info["total_videos"] == len(videos) * len(episodes)
    # GR00T's modality.json: its parts cover the state and action, its cameras are the videos.
    modality = json.load(open(os.path.join(root, "meta/modality.json")))
    for group in ("state", "action"):
        parts = sorted(modality[group].values(), key=lambda p: p["start"])
        assert parts[0]["start"] == 0 and all(a["end"] == b["start"] for a, b in zip(parts, parts[1:]))
        assert parts[-1]["end"] == info["features"][parts[0]["original_key"]]["shape"][0], group
    assert sorted(v["original_key"] for v in modality["video"].values()) == sorted(videos)
    return episodes, len(tasks)


def video_files(root, info, episodes, key):
    """(path, the episodes in it with their first frame) for every video file of a camera."""
    if info["codebase_version"] == "v2.1":
        for _, ep in episodes.iterrows():
            i = int(ep["episode_index"])
            yield os.path.join(root, info["video_path"].format(episode_chunk=i // info["chunks_size"], video_key=key, episode_index=i)), [(i, 0, int(ep["length"]))]
        return
    for (chunk, file), mine in episodes.groupby([f"videos/{key}/chunk_index", f"videos/{key}/file_index"]):
        path = os.path.join(root, info["video_path"].format(video_key=key, chunk_index=chunk, file_index=file))
        yield path, [(int(ep["episode_index"]), int(round(float(ep[f"videos/{key}/from_timestamp"]) * info["fps"])), int(ep["length"])) for _, ep in mine.iterrows()]


def psnr(a, b):
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 100.0 if mse == 0 else 10 * np.log10(255.0**2 / mse)


def read(root):
    """Checks a dataset and returns its info, frames table, episodes and decoded video frames
    (by (camera key, episode index))."""
    info = json.load(open(os.path.join(root, "meta/info.json")))
    version = info["codebase_version"]
    assert INFO_FIELDS[version] <= set(info), INFO_FIELDS[version] - set(info)
    features = info["features"]
    for name, dtype in DEFAULT_FEATURES.items():
        assert features[name]["dtype"] == dtype and features[name]["shape"] == [1], name
    videos = [k for k, f in features.items() if f["dtype"] == "video"]
    assert len(videos) == 2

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

    episodes, tasks = episodes_v21(root, info, videos) if version == "v2.1" else episodes_v30(root, videos)
    assert len(episodes) == info["total_episodes"] and tasks == info["total_tasks"]
    stats = json.load(open(os.path.join(root, "meta/stats.json")))
    for name in features:
        assert name in stats, name
        assert all(np.isfinite(np.asarray(stats[name][k], dtype=float)).all() for k in ("min", "max", "mean", "std")), name

    # Every video file: frames as many as its episodes say; each episode's frames by camera.
    decoded, files = {}, 0
    listed = glob.glob(os.path.join(root, "videos/**/*.mp4"), recursive=True)
    for key in videos:
        for path, mine in video_files(root, info, episodes, key):
            with av.open(path) as c:
                s = c.streams.video[0]
                assert s.codec_context.name == "h264" and s.width == features[key]["shape"][1] and s.height == features[key]["shape"][0]
                images = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
            assert len(images) == sum(n for _, _, n in mine), (path, len(images))
            for episode, start, n in mine:
                decoded[(key, episode)] = images[start : start + n]
            files += 1
    assert files == len(listed), "every video file is an episode's"
    print(f"read {version} dataset: {info['total_episodes']} episodes, {info['total_frames']} frames: parquet, tasks, stats and {files} video files")
    return info, data, episodes, decoded


def main(root):
    info, data, episodes, decoded = read(root)
    features = info["features"]
    videos = [k for k, f in features.items() if f["dtype"] == "video"]

    # The first episode simulated again from its identity and actions.
    import libero_integral  # here, so that tools/lerobot_load.py can use `read` without it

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
            frame = decoded[(key, int(ep["episode_index"]))][t]
            # Stored as openpi stores LIBERO's images: MuJoCo's render turned by 180°.
            worst = min(worst, psnr(frame, obs[cam][::-1, ::-1]))
        obs, *_ = env.step(np.asarray(action, dtype=np.float64))
    assert worst >= 35.0, worst
    print(f"episode 0 simulated again: {len(rows)} frames, worst PSNR {worst:.1f} dB")


if __name__ == "__main__":
    main(sys.argv[1])
