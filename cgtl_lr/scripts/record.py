"""cgtl-record: record grasp-throw attempts from the simulated cell as a LeRobotDataset.

    cgtl-record --dataset.repo_id=local/sim_seen --dataset.root=DIR --dataset.num_episodes=10 \\
        --episode.max_attempts=30 --scene.num_objects=8 --scene.objects=seen \\
        --policy.type=heuristic --seed=0 [--policy.path=CKPT] [--resume=true] [--workers=N] \
        [--executor=ray [--ray.address=auto|HOST:PORT]]
    cgtl-record --config_path=recorders/sim_seen.yaml [--overrides ...]
"""

from __future__ import annotations

import logging
import sys

import cgtl_lr  # noqa: F401  (GL backend first)
from cgtl_lr.scripts._exit import exit_now
from cgtl_lr.scripts.flags import FlagError, parse_flags
from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.recorders.recorder import RecordingError, record
from cgtl_lr.sim.objects import ObjectSpecError


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        cfg = parse_flags(RecordConfig, argv)
        summary = record(cfg)
    except (FlagError, RecordingError, ObjectSpecError, ValueError, FileNotFoundError) as exc:
        print(f"cgtl-record: {exc}", file=sys.stderr)
        return 2
    print(f"\nrecorded {summary.describe()}")
    print(f"dataset {summary.repo_id} is in {summary.root}")
    print(f"check it with: cgtl-dataset validate --repo-id {summary.repo_id} --root {summary.root}")
    return 0


def entry_point() -> None:
    exit_now(main())


if __name__ == "__main__":
    entry_point()
