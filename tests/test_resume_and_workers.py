"""Kill and resume, parallel shards, and determinism: episode e is the same whatever happens."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd

from cgtl_lr.datasets.validate import validate_dataset
from cgtl_lr.recorders.recorder import record

from conftest import tiny_record_config

SKIP = {"index", "timestamp"}


def numeric_frames(root) -> pd.DataFrame:
    files = sorted((root / "data").rglob("*.parquet"))
    data = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    return data.sort_values(["episode_index", "frame_index"]).reset_index(drop=True)


def assert_same_episodes(a: pd.DataFrame, b: pd.DataFrame, episodes) -> None:
    a = a[a.episode_index.isin(episodes)].reset_index(drop=True)
    b = b[b.episode_index.isin(episodes)].reset_index(drop=True)
    assert len(a) == len(b) > 0
    for column in a.columns:
        if column in SKIP or column.startswith(("observation.grasp_mask", "sim.segmentation")):
            continue
        left = np.stack([np.asarray(v, dtype=float).reshape(-1) for v in a[column]])
        right = np.stack([np.asarray(v, dtype=float).reshape(-1) for v in b[column]])
        np.testing.assert_array_equal(left, right, err_msg=column)


def test_same_seed_and_workers_give_identical_data(tiny_dataset, tmp_path):
    """Two workers record episodes 0 and 1 of the tiny dataset's configuration in parallel."""
    root = tmp_path / "sharded"
    summary = record(tiny_record_config(root, workers=2))
    assert validate_dataset(root) == []
    merged = numeric_frames(root)
    # As many attempts as the shards recorded together (each shard: its own episodes).
    assert summary.frames == len(merged) == tiny_dataset[1].frames
    assert summary.episodes == 2 and sorted(merged.episode_index.unique()) == [0, 1]
    assert not (root.parent / f".{root.name}.shards").exists()  # shards are merged, then removed
    assert_same_episodes(merged, numeric_frames(tiny_dataset[0]), [0, 1])


RECORD = [sys.executable, "-m", "cgtl_lr.scripts.record", "--dataset.repo_id=local/tiny",
          "--episode.max_attempts=3", "--scene.num_objects=3", "--seed=0", "--progress=false"]


def test_killed_recording_resumes_losing_only_the_unfinished_episode(tiny_dataset, tmp_path):
    root = tmp_path / "killed"
    journal = root.parent / f".{root.name}.journal"
    proc = subprocess.Popen(RECORD + [f"--dataset.root={root}", "--dataset.num_episodes=3"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while not (journal / "episode-000000.npz").exists():  # episode 0 finished: kill in episode 1
        assert proc.poll() is None, "the recording ended before it could be killed"
        assert time.time() < deadline
        time.sleep(0.05)
    time.sleep(0.5)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert (journal / "episode-000000.npz").exists()  # the finished episode survived the kill

    summary = record(tiny_record_config(root, episodes=3, resume=True))
    assert summary.episodes == 3
    assert validate_dataset(root) == []
    assert not journal.exists()
    resumed = numeric_frames(root)
    assert sorted(resumed.episode_index.unique()) == [0, 1, 2]
    # Episodes 0 and 1 equal those of an uninterrupted recording with the same seed.
    assert_same_episodes(resumed, numeric_frames(tiny_dataset[0]), [0, 1])


def test_resume_appends_to_a_finished_dataset(tiny_dataset, tmp_path):
    import shutil

    root = tmp_path / "grown"
    shutil.copytree(tiny_dataset[0], root)
    summary = record(tiny_record_config(root, episodes=3, resume=True))
    assert summary.episodes == 3 and validate_dataset(root) == []
    assert_same_episodes(numeric_frames(root), numeric_frames(tiny_dataset[0]), [0, 1])


def test_merged_stats_are_written_in_the_features_order(tmp_path):
    """The merge writes meta/stats.json in an order that changes from run to run; it is
    rewritten in info.json's order, so same-seed recordings give the same file."""
    import json

    from cgtl_lr.recorders.shards import order_stats_as_features

    meta = tmp_path / "meta"
    meta.mkdir()
    (meta / "info.json").write_text(json.dumps({"features": {"b": {}, "a": {}, "c": {}}}))
    stats = {"c": {"mean": [3.0]}, "extra": {"mean": [float("nan")]}, "a": {"mean": [1.0]}, "b": {"mean": [2.0]}}
    (meta / "stats.json").write_text(json.dumps(stats))
    order_stats_as_features(tmp_path)
    written = json.loads((meta / "stats.json").read_text())
    assert list(written) == ["b", "a", "c", "extra"]
    assert written["a"] == {"mean": [1.0]} and written["c"] == {"mean": [3.0]}
