"""Recording throughput: attempts per second into a LeRobot dataset, 1 and 2 workers.

    .venv/bin/python benchmarks/bench_record.py [--episodes 6] [--attempts 20] [--objects 8] \
        [--executor=local,ray] [--workers 1,2]

Each run records the same episodes (same seed) with the heuristic policy, video encoding and
the crash-safety journal included, into a temporary folder. Process start-up (importing
torch and lerobot, about 8 s per process) is reported separately from the recording rate.
Goal (issue 3): near-linear scaling up to the core count. `--executor=ray` runs the shards
as Ray tasks on a Ray instance this script starts on this machine (127.0.0.1), as
`cgtl-record --executor=ray` does without --ray.address; its start-up is included.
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


def run(executor: str, workers: int, args, base: Path) -> tuple[float, int, float, float]:
    root = base / f"{executor}{workers}"
    cfg = RecordConfig(
        dataset=DatasetRecordConfig(repo_id="bench/record", root=str(root), num_episodes=args.episodes),
        episode=EpisodeConfig(max_attempts=args.attempts), scene=SceneConfig(num_objects=args.objects),
        seed=args.seed, workers=workers, executor=executor, progress=False)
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
    parser.add_argument("--executor", default="local", help="comma-separated: local, ray")
    parser.add_argument("--workers", default="1,2", help="comma-separated worker counts")
    args = parser.parse_args()
    executors = args.executor.split(",")
    counts = [int(w) for w in args.workers.split(",")]
    base = Path(tempfile.mkdtemp(prefix="cgtl_bench_record_"))
    try:
        results = {(e, w): run(e, w, args, base) for e in executors for w in counts}
    finally:
        shutil.rmtree(base, ignore_errors=True)
    print(f"cores                : {os.cpu_count()}; a pure CPU loop in 2 processes runs "
          f"{machine_scaling():.2f}x as fast as in 1 (the ceiling for any 2-worker speed-up here)")
    for (executor, w), (t, n, start_up, rate) in results.items():
        print(f"{executor:5s} {w} worker{'s' if w > 1 else ' '}      : {n} attempts in {t:.1f} s wall "
              f"({n / t:.2f} attempts/s); {rate:.2f} attempts/s once recording ({start_up:.1f} s "
              f"start-up{', then the merge' if w > 1 or executor != 'local' else ''})")
    for executor in executors:
        if 1 in counts and 2 in counts:
            (t1, _, _, rate1), (t2, _, _, rate2) = results[executor, 1], results[executor, 2]
            print(f"{executor:5s} speed-up, 2 vs 1: {rate2 / rate1:.2f}x recording, {t1 / t2:.2f}x wall "
                  f"clock (linear: 2.00x on 2 cores)")
    frames = {n for _, n, _, _ in results.values()}
    assert len(frames) == 1, "the same seed must record the same attempts whatever the executor and workers"


if __name__ == "__main__":
    main()
