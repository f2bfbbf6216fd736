"""Record in N shards, each in its own process, then merge with lerobot's `aggregate_datasets`
(episodes e with e % N == shard i go to shard i). Each shard is `shard_task.record_shard`, run
in a local process (`--executor=local`) or as a Ray task (`--executor=ray`,
recorders/ray_shards.py); a shard already partly on disk (a resumed recording, a retried task)
carries on from its journal."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import time
from pathlib import Path
from typing import Callable

from cgtl_lr.datasets import schema as S
from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.recorders.episodes import make_writer
from cgtl_lr.recorders.shard_task import record_shard, shard_repo_id, shard_root
from cgtl_lr.recorders.writer import RecordingError, quiet_video_encoders


def shard_episodes_done(cfg: RecordConfig, root: Path) -> int:
    """Episodes the shards of an interrupted sharded recording already hold."""
    return sum(make_writer(cfg, shard_root(root, i), cfg.dataset.repo_id).recorded_episodes()
               for i in range(cfg.workers))


def order_stats_as_features(root: Path) -> None:
    """Rewrite meta/stats.json with its features in info.json's order. The merge writes them in
    an order that changes from run to run (the values do not), so two same-seed recordings would
    differ in that file alone."""
    stats_file, info_file = root / "meta" / "stats.json", root / "meta" / "info.json"
    if not stats_file.exists():
        return
    stats = json.loads(stats_file.read_text())
    order = list(json.loads(info_file.read_text())["features"])
    keys = [k for k in order if k in stats] + sorted(k for k in stats if k not in order)
    stats_file.write_text(json.dumps({k: stats[k] for k in keys}, indent=4))


def record_sharded(cfg: RecordConfig, root: Path, episode_ids: list[int],
                   progress: Callable[[dict], None]) -> dict:
    if (root / "meta" / "info.json").exists():
        raise RecordingError(
            f"dataset.root: {root} holds a merged dataset already; resume a sharded recording "
            f"before its merge, or record the missing episodes with --workers=1")
    shards = [shard_root(root, i) for i in range(cfg.workers)]
    assignments = [episode_ids[i::cfg.workers] for i in range(cfg.workers)]
    jobs = [(i, s, ids) for i, (s, ids) in enumerate(zip(shards, assignments)) if ids]
    if cfg.executor == "ray":
        from cgtl_lr.recorders.ray_shards import run_on_ray

        results = run_on_ray(cfg, jobs, progress)
    else:
        results = run_locally(cfg, jobs, progress)
    merge_shards(cfg, root, jobs)
    return {k: sum(r[k] for r in results) for k in results[0]}


def run_locally(cfg: RecordConfig, jobs: list[tuple[int, Path, list[int]]],
                progress: Callable[[dict], None]) -> list[dict]:
    """Each (index, shard root, episodes) in its own local process; their counts."""
    ctx = mp.get_context("spawn")  # a fresh process per worker: own GL context, own MuJoCo
    with ctx.Manager() as manager, ctx.Pool(len(jobs)) as pool:
        queue = manager.Queue()
        threads = max(1, (os.cpu_count() or 1) // cfg.workers)
        handles = [pool.apply_async(record_shard, (cfg, str(s), shard_repo_id(cfg, i), ids, queue, threads))
                   for i, s, ids in jobs]
        while not all(h.ready() for h in handles):
            while not queue.empty():
                progress(queue.get())
            time.sleep(0.05)
        while not queue.empty():
            progress(queue.get())
        return [h.get() for h in handles]  # re-raises a worker's error here


def merge_shards(cfg: RecordConfig, root: Path, jobs: list[tuple[int, Path, list[int]]]) -> None:
    """The jobs' shards, merged into `root` by lerobot's `aggregate_datasets`, then removed."""
    from lerobot.datasets.aggregate import aggregate_datasets

    used = [s for _, s, _ in jobs]
    quiet_video_encoders()
    # Each shard's data files are copied as they are (concatenate_data=False), not appended to
    # one growing file: with the image columns (grasp masks, segmentations) an append re-reads
    # and re-embeds every row already merged. The default recording's merge took 222 s that
    # way and 41 s this way (README, "Measured figures"); the rows, and what loads, are the same.
    aggregate_datasets(repo_ids=[shard_repo_id(cfg, i) for i, _, _ in jobs],
                       aggr_repo_id=cfg.dataset.repo_id, roots=used, aggr_root=root, concatenate_data=False)
    order_stats_as_features(root)
    for extra in (S.OBJECTS_FILE, S.CELL_FILE):  # our metadata, which aggregation does not know
        if (used[0] / extra).exists():
            shutil.copy(used[0] / extra, root / extra)
    shutil.rmtree(used[0].parent, ignore_errors=True)
