"""cgtl-eval: measure a policy (or an ARE-Net checkpoint).

A grasp-throw policy, on rounds of simulated attempts on one split (paper Eqs. 16-18):

    cgtl-eval --policy.path=outputs/train/cgtl/checkpoints/last   # or --policy.type=heuristic
              --eval.split=seen|unseen|new_position|far_position|custom --eval.rounds=3 \\
              --eval.attempts=20 --output_dir=DIR --seed=0 [--eval.max_failures_in_a_row=5]
              [--eval.objects=DIR|a.yaml,b.yaml --eval.box_offset="[0,0.1]" --eval.box_yaw_deg=0]

writes metrics.json (gsr, tsr, cr as {mean, std} over rounds, per-round and per-object rows),
attempts.csv (one row an attempt) and per_object.png to the output directory.

An ARE-Net checkpoint, on recorded throws:

    cgtl-eval --policy.path=outputs/train/are_net/checkpoints/last \\
              --dataset.repo_id=local/sim_seen [--dataset.root=DIR] [--all] [--output=FILE]

the mean squared error of k on the held-out test attempts of its training (or on every labelled
attempt of another dataset, or with --all), and the landing error of LTR (PE-AD with ARE-Net's
k) against the ideal projectile on those throws, per object.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cgtl_lr  # noqa: F401
from cgtl_lr.scripts._exit import exit_now
from cgtl_lr.utils.threads import configure_torch_threads


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    configure_torch_threads()  # one torch process: every core (CGTL_TORCH_THREADS overrides)
    if not _is_are_net_evaluation(argv):
        return evaluate_policy(argv)
    return evaluate_are_net_checkpoint(argv)


def _is_are_net_evaluation(argv: list[str]) -> bool:
    """ARE-Net is measured on a recorded dataset; everything else by acting in the simulator."""
    if any(a.startswith("--dataset.") for a in argv):
        return True
    for i, a in enumerate(argv):
        value = a.split("=", 1)[1] if a.startswith("--policy.path=") else (
            argv[i + 1] if a == "--policy.path" and i + 1 < len(argv) else None)
        if value and (Path(value) / "config.json").is_file():
            return json.loads((Path(value) / "config.json").read_text()).get("type") == "are_net"
    return False


def evaluate_policy(argv: list[str]) -> int:
    import logging

    from cgtl_lr.evaluation.runner import EvalConfig, evaluate
    from cgtl_lr.scripts.flags import FlagError, parse_flags
    from cgtl_lr.sim.objects import ObjectSpecError

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        cfg = parse_flags(EvalConfig, argv)
        metrics = evaluate(cfg)
    except (FlagError, ValueError, FileNotFoundError, ObjectSpecError, RuntimeError) as exc:
        print(f"cgtl-eval: {exc}", file=sys.stderr)
        return 2
    out = cfg.resolved_output_dir()
    print(f"{metrics['policy']} on the {metrics['split']} split, {metrics['rounds']} rounds of "
          f"{metrics['attempts_per_round']} attempts (seed {metrics['seed']}):")
    for name in ("gsr", "tsr", "cr"):
        m = metrics[name]
        print(f"  {name.upper()}: {_pct(m['mean'])} +- {_pct(m['std'])}")
    truth = metrics.get("throw_truth")
    if truth is not None:
        share = {k: _pct(truth[k]["rate"]) for k in
                 ("touchdown_in_target", "rest_in_target", "bounced_out", "detector_agrees")}
        print(f"  by the simulator's truth ({truth['throws']} throws): came down over the target "
              f"{share['touchdown_in_target']}, rested in it {share['rest_in_target']}, bounced out "
              f"{share['bounced_out']}; the detected compartment is where it rested in "
              f"{share['detector_agrees']}")
        dx, dy = (100 * v for v in truth["median_touchdown_offset"])
        ways = {k: ", ".join(f"{n} {c}" for n, c in truth[k].items() if c) or "none"
                for k in ("misses", "bounce_outs")}
        print(f"  touch-downs a median {dx:+.1f} / {dy:+.1f} cm from the target's centre (dx along the box's "
              f"columns / dy away from the robot); misses: {ways['misses']}; bounce-outs: {ways['bounce_outs']}")
    print(f"  {'object':16s} {'throws':>6s} {'TSR':>6s} {'landing err cm':>14s} {'grasp-CoM cm':>12s}")
    for name, row in metrics["per_object"].items():
        err = row["median_landing_error"]
        off = row["mean_grasp_offset_from_com"]
        print(f"  {name:16s} {row['throws']:6d} {_pct(row['tsr']):>6s} "
              f"{100 * err if err == err else float('nan'):14.1f} {100 * off if off == off else float('nan'):12.1f}")
    print(f"metrics, attempts and figures (per_object.png, landings.png) are in {out}")
    return 0


def _pct(x: float) -> str:
    return "  n/a" if x != x else f"{100 * x:.1f}%"


def evaluate_are_net_checkpoint(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cgtl-eval", description="Measure an ARE-Net checkpoint.")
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
