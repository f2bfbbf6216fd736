"""cgtl-eval: measure a trained checkpoint.

    cgtl-eval --policy.path=outputs/train/are_net/checkpoints/last \\
              --dataset.repo_id=local/sim_seen [--dataset.root=DIR] [--all]

For an ARE-Net checkpoint: the mean squared error of k on the held-out test attempts of its
training (or on every labelled attempt of another dataset, or with --all), and the landing
error of LTR (PE-AD with ARE-Net's k) against the ideal projectile on those throws, per object.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cgtl_lr  # noqa: F401
from cgtl_lr.scripts._exit import exit_now


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cgtl-eval", description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy.path", dest="policy_path", required=True)
    parser.add_argument("--dataset.repo_id", dest="repo_id", required=True)
    parser.add_argument("--dataset.root", dest="root", default=None)
    parser.add_argument("--all", action="store_true", help="every labelled attempt, not the test split")
    parser.add_argument("--output", default=None, help="write the metrics as JSON here")
    args = parser.parse_args(argv)
    path = Path(args.policy_path)
    config = path / "config.json"
    if not config.is_file():
        print(f"cgtl-eval: policy.path: expected a checkpoint directory with config.json, got {path}",
              file=sys.stderr)
        return 2
    policy_type = json.loads(config.read_text()).get("type")
    if policy_type != "are_net":
        print(f"cgtl-eval: policy.path: {path} is a {policy_type!r} checkpoint; this command "
              f"evaluates are_net checkpoints", file=sys.stderr)
        return 2
    from cgtl_lr.learning.are_net import evaluate_are_net

    root = Path(args.root) if args.root else Path("outputs") / "datasets" / args.repo_id
    result = evaluate_are_net(path, root, use_test_split=not args.all)
    print(f"ARE-Net {path} on {args.repo_id} ({result['evaluated_on']}):")
    print(f"  test MSE of k: {result['k_mse']:.2e} (N s/m)^2   (paper: 4.45e-03)")
    print(f"  median landing error: LTR {100 * result['ltr_median_landing_error']:.1f} cm, "
          f"ideal projectile {100 * result['ipe_median_landing_error']:.1f} cm")
    print(f"  {'object':16s} {'throws':>6s} {'k label':>8s} {'k pred':>8s} {'LTR cm':>7s} {'IPE cm':>7s}")
    for name, row in result["per_object"].items():
        print(f"  {name:16s} {row['throws']:6d} {row['k_label']:8.3f} {row['k_predicted']:8.3f} "
              f"{100 * row['ltr_median_error']:7.1f} {100 * row['ipe_median_error']:7.1f}")
    if args.output:
        Path(args.output).write_text(json.dumps(result, indent=1))
    return 0


def entry_point() -> None:
    exit_now(main())


if __name__ == "__main__":
    entry_point()
