"""Recording throughput: attempts per second into a LeRobot dataset, 1 and 2 worker processes.

    .venv/bin/python benchmarks/bench_record.py [--episodes 6] [--attempts 20] [--objects 8]

Each run records the same episodes (same seed) with the heuristic policy, video encoding and
the crash-safety journal included, into a temporary folder. Process start-up (importing
torch and lerobot, about 8 s per process) is reported separately from the recording rate.
Goal (issue 3): near-linear scaling up to the core count.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import cgtl_lr  # noqa: F401
from cgtl_lr.recorders.config import DatasetRecordConfig, EpisodeConfig, RecordConfig
from cgtl_lr.recorders.recorder import record
from cgtl_lr.sim.config import SceneConfig


def run(workers: int, args, base: Path) -> tuple[float, int, float]:
    root = base / f"workers{workers}"
    cfg = RecordConfig(
        dataset=DatasetRecordConfig(repo_id="bench/record", root=str(root), num_episodes=args.episodes),
        episode=EpisodeConfig(max_attempts=args.attempts), scene=SceneConfig(num_objects=args.objects),
        seed=args.seed, workers=workers, progress=False)
    stamps: list[float] = []

    def on_event(event):
        if event.get("attempt"):
            stamps.append(time.perf_counter())

    start = time.perf_counter()
    summary = record(cfg, on_event=on_event)
    total = time.perf_counter() - start
    steady = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else float("nan")
    return total, summary.frames, stamps[0] - start, steady


def _spin(_: int) -> float:
    start = time.perf_counter()
    x = 0
    for i in range(6_000_000):
        x += i * i
    return time.perf_counter() - start


def machine_scaling() -> float:
    """What two processes get from this machine at all: a pure CPU loop, 1 vs 2 at once."""
    import multiprocessing as mp

    one = _spin(0)
    with mp.get_context("spawn").Pool(2) as pool:
        start = time.perf_counter()
        pool.map(_spin, [0, 1])
        two = time.perf_counter() - start
    return 2 * one / two


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--attempts", type=int, default=20)
    parser.add_argument("--objects", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    base = Path(tempfile.mkdtemp(prefix="cgtl_bench_record_"))
    try:
        results = {w: run(w, args, base) for w in (1, 2)}
    finally:
        shutil.rmtree(base, ignore_errors=True)
    print(f"cores                : {os.cpu_count()}; a pure CPU loop in 2 processes runs "
          f"{machine_scaling():.2f}x as fast as in 1 (the ceiling for any 2-worker speed-up here)")
    t1, n1, start1, rate1 = results[1]
    t2, n2, start2, rate2 = results[2]
    print(f"1 worker             : {n1} attempts in {t1:.1f} s wall ({n1 / t1:.2f} attempts/s); "
          f"{rate1:.2f} attempts/s once recording ({start1:.1f} s start-up)")
    print(f"2 workers            : {n2} attempts in {t2:.1f} s wall ({n2 / t2:.2f} attempts/s); "
          f"{rate2:.2f} attempts/s once recording ({start2:.1f} s start-up, then the merge)")
    print(f"speed-up, 2 vs 1     : {rate2 / rate1:.2f}x recording, {t1 / t2:.2f}x wall clock "
          f"(linear: 2.00x on 2 cores)")
    assert n1 == n2, "the same seed must record the same attempts whatever the worker count"


if __name__ == "__main__":
    main()
