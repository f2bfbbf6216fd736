"""cgtl-bench-draws: several `cgtl-bench-paper` draws (one seed each) pooled into one set of tables.

    cgtl-bench-draws --runs='[outputs/bench_paper,outputs/bench_paper_seed1,outputs/bench_paper_seed2]' \\
        [--output_dir=outputs/bench_draws] [--cross='[cgtl]'] [--cross_split=seen] [--eval_workers=2]

Writes summary.json (bench-paper's schema, the rates pooled, with `draws`), tables.md, one CSV a
table, orderings.png and the far study's table and figure, and prints the orderings. With
--cross, each named method's checkpoint of every draw is also evaluated on every other draw's
scenes (cross_<method>.md: the training draw's effect told from the scenes').
"""

from __future__ import annotations

import sys
from pathlib import Path

from cgtl_lr.evaluation.bench_draws import BenchDrawsConfig, run_draws
from cgtl_lr.scripts._exit import exit_now
from cgtl_lr.scripts.flags import FlagError, parse_flags


def _points(interval) -> str:
    lo, hi = interval
    return f"[{100 * lo:+.1f}, {100 * hi:+.1f}]"


def main(argv: list[str] | None = None) -> int:
    try:
        cfg = parse_flags(BenchDrawsConfig, argv)
        summary = run_draws(cfg)
    except (FlagError, ValueError) as exc:
        print(f"cgtl-bench-draws: {exc}", file=sys.stderr)
        return 2
    out = Path(cfg.output_dir)
    print((out / "tables.md").read_text())
    seeds = ", ".join(str(d["seed"]) for d in summary["draws"])
    print(f"orderings over seeds {seeds} (pooled difference, its 95 % interval; each draw's; t interval over draws):")
    for row in summary["orderings"]:
        each = " ".join(f"{100 * d['diff']:+.1f}" for d in row["draws"])
        print(f"{row['split']:13s} {row['metric'].upper()} {row['a']} > {row['b']}: {100 * row['diff']:+.1f} "
              f"{_points(row['ci95'])} {'holds' if row['holds'] else 'not shown'}; draws {each}"
              f"{' (every draw)' if row['every_draw'] else ''}; across draws {_points(row['ci95_across_draws'])}")
    for method in summary.get("cross", {}):
        print("\n" + (out / f"cross_{method}.md").read_text())
    print(f"tables, orderings.png, far_study.md and summary.json are in {out}")
    return 0


def entry_point() -> None:
    exit_now(main())


if __name__ == "__main__":
    entry_point()
