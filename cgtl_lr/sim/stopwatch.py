"""Wall-clock time per stage of the simulator (physics, render, planning), summed over a run.

`with stopwatch("physics"): ...` adds the block's duration to `stopwatch.totals["physics"]`,
also when the block raises. benchmarks/bench_sim.py reads the totals to show where an
attempt's time goes.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

STAGES = ("physics", "render", "planning")


class Stopwatch:
    def __init__(self, stages: tuple[str, ...] = STAGES):
        self.totals: dict[str, float] = dict.fromkeys(stages, 0.0)

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.totals[stage] += time.perf_counter() - start
