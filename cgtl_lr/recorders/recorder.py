"""Record grasp-throw attempts from the simulated cell into a LeRobotDataset v3.0.

`record(cfg)` is what `cgtl-record` runs: check the destination, record the bin sessions in
this process (recorders/episodes.py) or in `--workers` shards (recorders/shards.py: local
processes, or Ray tasks with `--executor=ray`), then write the dataset card. One episode is one bin session, one frame one attempt.

Crash safety: every finished episode is journaled before the next begins, so a recording
killed at any moment loses only the episode in progress; `--resume=true` repairs the dataset
and carries on (recorders/writer.py).
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from cgtl_lr.datasets.card import dataset_statistics, write_dataset_card
from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.recorders.episodes import episode_seed, make_writer, record_episodes
from cgtl_lr.recorders.shards import record_sharded, shard_episodes_done
from cgtl_lr.recorders.writer import RecordingError

__all__ = ["RecordSummary", "RecordingError", "check_writable", "episode_seed", "record"]

# Room one attempt takes on disk (videos, parquet and staging PNGs), measured with margin.
BYTES_PER_ATTEMPT = 400_000
MIN_FREE_BYTES = 50_000_000


@dataclass
class RecordSummary:
    root: str
    repo_id: str
    episodes: int
    frames: int
    grasp_success_rate: float
    throw_success_rate: float
    invalid_attempts: int
    seconds: float
    recorded_now: int = 0  # episodes this call recorded (0: the dataset was complete already)

    def describe(self) -> str:
        return (f"{self.episodes} episodes, {self.frames} attempts "
                f"(grasp success {100 * self.grasp_success_rate:.0f} %, throws into the target "
                f"{100 * self.throw_success_rate:.0f} % of throws, {self.invalid_attempts} invalid) "
                f"in {self.seconds:.0f} s")


def check_writable(root: Path, expected_attempts: int) -> None:
    """Fail before the first attempt when the root cannot take the recording."""
    probe_dir = root if root.exists() else root.parent
    try:
        probe_dir.mkdir(parents=True, exist_ok=True)
        probe = probe_dir / f".cgtl_write_probe_{os.getpid()}"
        probe.write_bytes(b"cgtl")
        probe.unlink()
    except OSError as exc:
        raise RecordingError(
            f"dataset.root: cannot write to {probe_dir} ({exc.strerror or exc}); choose a "
            f"writable --dataset.root") from exc
    free = shutil.disk_usage(probe_dir).free
    needed = MIN_FREE_BYTES + expected_attempts * BYTES_PER_ATTEMPT
    if free < needed:
        raise RecordingError(
            f"dataset.root: {probe_dir} has {free / 1e6:.0f} MB free, the recording needs about "
            f"{needed / 1e6:.0f} MB ({expected_attempts} attempts); free some space or record "
            f"fewer episodes")


class Progress:
    """One tqdm bar over episodes, with attempts/s and running success rates."""

    def __init__(self, total: int, enabled: bool, initial: int = 0):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=initial, unit="episode", disable=not enabled,
                        dynamic_ncols=True, desc="recording")
        self.start = None  # the clock starts with the first attempt, not with the imports
        self.attempts = self.grasps = self.throws = self.hits = 0

    def __call__(self, event: dict) -> None:
        if event.get("attempt"):
            if self.start is None:
                self.start = time.perf_counter()
            self.attempts += 1
            self.grasps += event["grasp"]
            self.throws += event["thrown"]
            self.hits += event["hit"]
            elapsed = max(1e-6, time.perf_counter() - self.start)
            self.bar.set_postfix(attempts=self.attempts, per_s=f"{self.attempts / elapsed:.2f}",
                                 grasp=f"{100 * self.grasps / self.attempts:.0f}%",
                                 throw=f"{100 * self.hits / max(1, self.throws):.0f}%",
                                 refresh=False)
            self.bar.refresh()
        if "episode_done" in event:
            self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def record(cfg: RecordConfig, on_event: Callable[[dict], None] | None = None) -> RecordSummary:
    """Record `cfg.dataset.num_episodes` bin sessions; returns what is on disk.

    `on_event(event)` receives each attempt (`text` describes it) and each saved episode
    instead of the progress bar.
    """
    cfg.validate()
    start = time.perf_counter()
    root = cfg.dataset.resolved_root().expanduser().resolve()
    if (root / "meta" / "info.json").exists() and not cfg.resume:
        raise RecordingError(
            f"dataset.root: {root} already holds a dataset; pass --resume=true to add the missing "
            f"episodes, or choose another --dataset.root (nothing was changed)")
    check_writable(root, cfg.dataset.num_episodes * cfg.episode.max_attempts)
    episode_ids = list(range(cfg.dataset.num_episodes))
    sharded = cfg.workers > 1 or cfg.executor != "local"
    if not sharded:
        done = min(len(episode_ids), make_writer(cfg, root, cfg.dataset.repo_id).recorded_episodes())
    else:
        done = shard_episodes_done(cfg, root)
    bar = Progress(len(episode_ids), cfg.progress and on_event is None, initial=done)
    try:
        if done < len(episode_ids):
            if not sharded:
                record_episodes(cfg, root, cfg.dataset.repo_id, episode_ids, on_event or bar)
            else:
                record_sharded(cfg, root, episode_ids, on_event or bar)
    finally:
        bar.close()
    write_dataset_card(root, cfg.dataset.repo_id)
    stats = dataset_statistics(root)
    return RecordSummary(str(root), cfg.dataset.repo_id, stats["episodes"], stats["frames"],
                         stats["grasp_success_rate"], stats["throw_success_rate"], stats["invalid"],
                         time.perf_counter() - start, recorded_now=len(episode_ids) - done)
