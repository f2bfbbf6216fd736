"""The throw alone: each heuristic grasp's throw replayed with every throw reference.

    .venv/bin/python benchmarks/bench_throw.py [--grasps 90] [--objects seen|unseen] [--json PATH]
        [--are-net outputs/train/are_net/checkpoints/last] [--cgtl outputs/train/cgtl/checkpoints/last]
        [--sweep 27] [--aim-beyond 0.015] [--box-offset 0 0.1] [--rival NAME=CHECKPOINT ...]

On N heuristic grasps (fixed seeds), the cell holding the object is saved and the throw is
replayed from that state with the ideal projectile, PE-AD with the object's own calibrated k
(true_k), LTR (the trained ARE-Net) and LTR + MTC-Net (a trained CGTL policy), and swept over
0.6-1.9x the drag-free speed (oracle: some speed hits). Each --rival is another trained CGTL
policy thrown from the same states (mtc_NAME), counted against --cgtl grasp by grasp. Hits are throws that come to rest in
the target compartment. Also: the touch-down detector's median distance from the true centre
of mass at the first contact, and the 80th percentile of |k-bar(touch-down) - k-bar(true)|.
Goals (issue 12): ltr_tsr >= 0.80 and within 5 points of true_k_tsr, ltr_mtc_tsr >= 0.88
(seen); ltr_tsr >= 0.75 (unseen); touch-down median <= 1.5 cm; label_k_error_p80 <= 0.01.
A missing checkpoint leaves its reference out (null in the JSON).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import cgtl_lr  # noqa: F401
from cgtl_lr.evaluation.throw_bench import ThrowBenchConfig, run_throw_bench


def provenance(path: Path) -> str:
    """What a checkpoint is and how it was made (its train_info.json, when it has one)."""
    info_file = path / "train_info.json"
    run_config = path.parent.parent / "train_config.json"  # a cgtl-train run: <run>/checkpoints/last
    if not info_file.is_file() and run_config.is_file():
        cfg = json.loads(run_config.read_text())
        log = path.parent.parent / "train_log.csv"
        rows = [r.split(",") for r in log.read_text().splitlines()[1:]] if log.is_file() else []
        steps = max((int(r[1]) for r in rows if r[0] == "offline"), default="?")
        return (f"{path}\n      made by: cgtl-train --config policies/cgtl.yaml (run config {run_config}: "
                f"dataset {cfg.get('dataset', {}).get('root')}, ARE-Net {cfg.get('policy', {}).get('are_net_path')}, "
                f"{steps} offline updates logged; the checkpoint is saved every 100)")
    if not info_file.is_file():
        return f"{path} (no train_info.json)"
    info = json.loads(info_file.read_text())
    made = info.get("command") or f"trained on {info.get('dataset')} for {info.get('steps')} steps"
    return f"{path}\n      made by: {made}"


def load(args):
    ltr = cgtl = None
    are_net = Path(args.are_net)
    if (are_net / "config.json").is_file():
        from cgtl_lr.policies.factory import PolicyChoice, load_throw_reference

        ltr = load_throw_reference(PolicyChoice(throw_reference="ltr", are_net_path=str(are_net)))
        print(f"ARE-Net (ltr): {provenance(are_net)}")
    else:
        print(f"ARE-Net (ltr): none at {are_net}, ltr left out")
    cgtl_path = Path(args.cgtl)
    if (cgtl_path / "config.json").is_file():
        from cgtl_lr.policies.factory import load_trained_policy

        cgtl = load_trained_policy(cgtl_path)
        cgtl.epsilon = 0.0
        print(f"CGTL (ltr_mtc): {provenance(cgtl_path)}")
    else:
        print(f"CGTL (ltr_mtc): none at {cgtl_path}, ltr_mtc left out")
    rivals = {}
    for spec in args.rival:
        name, sep, path = spec.partition("=")
        if not (sep and name and (Path(path) / "config.json").is_file()):
            raise SystemExit(f"--rival: expected NAME=CHECKPOINT with CHECKPOINT/config.json, got {spec!r}")
        from cgtl_lr.policies.factory import load_trained_policy

        rivals[name] = load_trained_policy(Path(path))
        rivals[name].epsilon = 0.0
        print(f"rival (mtc_{name}): {provenance(Path(path))}")
    return ltr, cgtl, rivals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--grasps", type=int, default=90)
    parser.add_argument("--objects", default="seen")
    parser.add_argument("--json", default=None, help="write the results here")
    parser.add_argument("--are-net", default="outputs/train/are_net/checkpoints/last")
    parser.add_argument("--cgtl", default="outputs/train/cgtl/checkpoints/last")
    parser.add_argument("--sweep", type=int, default=27, help="speeds of the oracle sweep")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--elevation", type=float, default=None,
                        help="the throw's release elevation [deg] (the cell's 45 when not given)")
    parser.add_argument("--aim-beyond", type=float, default=0.0,
                        help="also throw true_k and ltr aimed this far past the compartment's centre [m]")
    parser.add_argument("--box-offset", type=float, nargs=2, default=(0.0, 0.0), metavar=("X", "Y"),
                        help="move the box this far [m] (the new-position split's is 0 0.1)")
    parser.add_argument("--rival", action="append", default=[], metavar="NAME=CHECKPOINT",
                        help="another trained CGTL policy, thrown from the same states as --cgtl")
    parser.add_argument("--no-lever", action="store_true",
                        help="every reference from the tool point (the paper's), not the held object's centre")
    args = parser.parse_args()
    if args.grasps < 1:
        parser.error(f"--grasps: expected an integer >= 1, got {args.grasps}")
    import torch

    torch.set_num_threads(1)
    ltr, cgtl, rivals = load(args)
    cfg = ThrowBenchConfig(grasps=args.grasps, objects=args.objects, sweep=args.sweep, seed=args.seed,
                           lever=not args.no_lever, aim_beyond=args.aim_beyond,
                           elevation_deg=args.elevation, box_offset=tuple(args.box_offset))
    start = time.perf_counter()

    def progress(n, record):
        hits = " ".join(f"{k}={'hit' if v else '-'}" for k, v in record.hits.items())
        print(f"  {n:3d}/{cfg.grasps} {record.object_name:15s} {hits} oracle={'hit' if any(record.sweep_hits) else '-'}",
              flush=True)

    result = run_throw_bench(cfg, ltr, cgtl, progress, rivals)
    result["seconds"] = time.perf_counter() - start
    result["machine"] = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    result["checkpoints"] = {"ltr": args.are_net if ltr else None, "ltr_mtc": args.cgtl if cgtl else None,
                             **{f"mtc_{n}": spec.partition("=")[2] for n, spec in zip(rivals, args.rival)}}
    print(f"\n{result['grasps']} grasps of {args.objects} objects, {result['seconds']:.0f} s:")
    print(f"  {'reference':10s} {'TSR':>6s}")
    names = ("ideal", "true_k", "ltr", "ltr_mtc", "oracle") + (("true_k_beyond", "ltr_beyond") if args.aim_beyond else ())
    for name in names:
        value = result[f"{name}_tsr"]
        print(f"  {name:13s} {'n/a' if value is None else f'{100 * value:5.1f}%':>6s}")
    for name, rival in result["rivals"].items():
        print(f"  mtc_{name:9s} {100 * rival['tsr']:5.1f}%  ({rival['only_this']} grasps hit only by it, "
              f"{rival['only_ltr_mtc']} only by ltr_mtc)")
    for name, pair in result["paired"].items():
        print(f"  {name} aimed {100 * args.aim_beyond:.1f} cm past the centre: {pair['only_beyond']} grasps hit only "
              f"that way, {pair['only_centre']} only at the centre")
    td, k80 = result["touchdown_error_median_m"], result["label_k_error_p80"]
    print(f"  touch-down vs true first contact (centre of mass): median "
          f"{'n/a' if td is None else f'{100 * td:.2f} cm'} over {result['touchdown_throws']} throws")
    print(f"  |k-bar(touch-down) - k-bar(true)|: p80 {'n/a' if k80 is None else f'{k80:.4f}'} N s/m, "
          f"within 0.01 for {100 * (result['label_k_within_0_01'] or 0):.0f} %")
    print(f"  hit window (widest run of hitting sweep speeds): median "
          f"{result['hit_window_median_m_s'] or float('nan'):.2f} m/s")
    print(f"  {'object':15s} {'n':>3s} " + " ".join(f"{n:>7s}" for n in ("ideal", "true_k", "ltr", "ltr_mtc", "oracle")))
    for name, row in sorted(result["per_object"].items()):
        print(f"  {name:15s} {row['grasps']:3d} " + " ".join(f"{row[n]:7d}" for n in ("ideal", "true_k", "ltr", "ltr_mtc", "oracle")))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=1))
        print(f"results: {args.json}")


if __name__ == "__main__":
    main()
