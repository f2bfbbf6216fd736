"""Speed and accuracy of `cgtl_lr.physics.pead` (projectile with linear air drag).

Run:  .venv/bin/python benchmarks/bench_pead.py [--n 1000000] [--seed 0]

Prints labelled figures and exits 1 if a target is missed:
  * release_speed (closed form): >= 1e6 solves/s on a batch of 1e6 targets;
  * closed form >= 1000x faster per target than method="lm";
  * landing error < 1e-6 m against an independent ODE integration.
Targets are drawn uniformly from m 0.01-0.2 kg, k 0-0.1 N s/m, angle 30-60 deg,
distance 0.5-2 m, height -0.5..+0.1 m.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from cgtl_lr.physics import (
    GRAVITY,  # noqa: E402
    NoSolution,
    drag_coefficient,
    release_speed,
    release_speed_with_reason,
)
from cgtl_lr.physics.ode import integrated_landing_distance  # noqa: E402

G = GRAVITY
TARGET_SOLVES_PER_S = 1e6
TARGET_RATIO_VS_LM = 1000.0
TARGET_LANDING_ERROR_M = 1e-6


def random_targets(n: int, rng: np.random.Generator):
    """(distance, height, mass, k, angle) arrays over the benchmark ranges."""
    mass = rng.uniform(0.01, 0.2, n)
    k = rng.uniform(0.0, 0.1, n)
    angle = np.deg2rad(rng.uniform(30.0, 60.0, n))
    distance = rng.uniform(0.5, 2.0, n)
    height = rng.uniform(-0.5, 0.1, n)
    return distance, height, mass, k, angle


def best_time(fn, repeats: int = 3) -> float:
    """Best wall time [s] of ``repeats`` calls of ``fn``."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1_000_000, help="batch size for solves/s")
    parser.add_argument("--n-lm", type=int, default=200, help="targets for method='lm'")
    parser.add_argument("--n-ode", type=int, default=300, help="targets checked against the ODE")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    failures = []

    # --- closed form throughput -------------------------------------------
    d, h, m, k, a = random_targets(args.n, rng)
    speed, reason = release_speed_with_reason(d, h, m, k, a)  # warm-up
    t_cf = best_time(lambda: release_speed(d, h, m, k, a))
    rate = args.n / t_cf
    n_ok = int(np.count_nonzero(reason == NoSolution.OK))
    print(f"release_speed closed form : {rate:.3e} solves/s "
          f"(batch {args.n}, best of 3, {t_cf * 1e3:.1f} ms; {n_ok} solved, "
          f"{args.n - n_ok} no solution)  target >= {TARGET_SOLVES_PER_S:.0e}")
    if rate < TARGET_SOLVES_PER_S:
        failures.append("closed-form throughput")

    # --- Levenberg-Marquardt per target -------------------------------------
    dl, hl, ml, kl, al = random_targets(args.n_lm, rng)
    start = time.perf_counter()
    v_lm = release_speed(dl, hl, ml, kl, al, method="lm")
    t_lm = (time.perf_counter() - start) / args.n_lm
    t_cf_each = t_cf / args.n
    ratio = t_lm / t_cf_each
    lm_diff = np.nanmax(np.abs(v_lm - release_speed(dl, hl, ml, kl, al)))
    print(f"release_speed method='lm' : {t_lm * 1e6:.1f} us/target ({args.n_lm} targets); "
          f"max |v_lm - v_closed| = {lm_diff:.2e} m/s")
    print(f"closed form per target    : {t_cf_each * 1e9:.1f} ns/target")
    print(f"speed ratio lm/closed     : {ratio:.0f}x  target >= {TARGET_RATIO_VS_LM:.0f}x")
    if not ratio >= TARGET_RATIO_VS_LM:
        failures.append("ratio vs LM")

    # --- accuracy against the ODE -------------------------------------------
    do, ho, mo, ko, ao = random_targets(args.n_ode, rng)
    vo, ro = release_speed_with_reason(do, ho, mo, ko, ao)
    solved = ro == NoSolution.OK
    cases = zip(vo[solved], ao[solved], ho[solved], mo[solved], ko[solved])
    x_ode = np.array([integrated_landing_distance(*p) for p in cases])
    err = np.abs(x_ode - do[solved])
    max_err = np.max(err) if err.size else np.nan
    print(f"max landing error vs ODE  : {max_err:.2e} m ({int(solved.sum())} targets, "
          f"{int((~solved).sum())} without solution skipped)  "
          f"target < {TARGET_LANDING_ERROR_M:.0e}")
    if not (np.all(np.isfinite(err)) and max_err < TARGET_LANDING_ERROR_M):
        failures.append("landing error vs ODE")

    # --- drag_coefficient ---------------------------------------------------
    # Synthetic throws: the speeds solved above for the known k.
    k_rec = drag_coefficient(speed, d, h, m, a)
    t_drag = best_time(lambda: drag_coefficient(speed, d, h, m, a))
    k_err = np.nanmax(np.abs(k_rec - k))
    print(f"drag_coefficient          : {args.n / t_drag:.3e} solves/s (batch {args.n}, "
          f"best of 3); max |k_rec - k| = {k_err:.2e} N s/m")

    if failures:
        print("MISSED: " + ", ".join(failures))
        return 1
    print("all targets met")
    return 0


if __name__ == "__main__":
    sys.exit(main())
