"""cgtl-bench-paper: the paper's Tables I-IV and Figs. 6-8 in simulation, in one command.

    cgtl-bench-paper [--preset=reduced|full] [--methods='[cgtl,g_ltr,g_ipe]'] \\
        [--splits='[seen,unseen,new_position]'] [--rounds=3] [--attempts=50] [--eval_workers=2] \\
        [--grasp_offline_steps=N] [--offline_steps=N] [--online_attempts=N] \\
        [--output_dir=outputs/bench_paper] [--are_net_path=CKPT] [--seed=0] [--retrain_changed=true]

Stages already done (their results on disk) are skipped: rerun the command to resume. A run on
disk trained with other settings than today's (a default changed since) is refused;
`--retrain_changed=true` moves it aside (<run>.before-<time>) and trains it again.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import cgtl_lr  # noqa: F401  (GL backend first)
import cgtl_lr.policies.are_net  # noqa: F401  (registers the policy config types)
import cgtl_lr.policies.cgtl  # noqa: F401
from cgtl_lr.evaluation.bench_paper import BenchPaperConfig, run_bench
from cgtl_lr.scripts._exit import exit_now
from cgtl_lr.utils.threads import configure_torch_threads
from cgtl_lr.scripts.flags import FlagError, parse_flags
from cgtl_lr.sim.objects import ObjectSpecError


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    configure_torch_threads()  # one torch process: every core (CGTL_TORCH_THREADS overrides)
    try:
        cfg = parse_flags(BenchPaperConfig, argv)
        summary = run_bench(cfg)
    except (FlagError, ValueError, FileNotFoundError, ObjectSpecError) as exc:
        print(f"cgtl-bench-paper: {exc}", file=sys.stderr)
        return 2
    print((Path(cfg.output_dir) / "tables.md").read_text())
    for row in summary["orderings"]:
        lo, hi = row["ci95"]
        print(f"{row['split']:13s} {row['metric'].upper()} {row['a']} > {row['b']}: {100 * row['diff']:+.1f} points "
              f"(95 % {100 * lo:+.1f} to {100 * hi:+.1f}) {'holds' if row['holds'] else 'not shown'}")
    print(f"tables, figures, summary.json and per-method results are in {cfg.output_dir} "
          f"({summary['minutes']:.0f} min)")
    return 0


def entry_point() -> None:
    exit_now(main())


if __name__ == "__main__":
    entry_point()
