"""The paper's three rates (Eqs. 16-18) from per-attempt outcomes.

    GSR = M_g / N_g   successful grasps over all grasps
    TSR = M_T / M_a   throws into the target compartment over all throws (one per held object)
    CR  = M_T / N_a   throws into the target compartment over all attempts

An attempt whose physics diverged is not counted in any of them (a real cell would repeat it).
A round with no throw has no TSR (NaN); means and spreads over rounds skip it. The spread is the
sample standard deviation over rounds, as in the paper's tables (three rounds of 20 attempts).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class Outcome:
    """One evaluated attempt."""

    round: int
    object: str  # the grasped object's name ("" when nothing was grasped)
    grasp_success: bool
    thrown: bool
    throw_success: bool
    valid: bool = True
    landing_error: float = math.nan  # m, detected landing to the target centre
    grasp_offset_from_com: float = math.nan  # m, horizontal TCP distance from the object's CoM
    speed: float = math.nan  # executed release speed [m/s]
    overspeed: bool = False  # the request exceeded what the UR3's joint speeds allow

    def as_row(self) -> dict:
        return asdict(self)


def rates(outcomes: list[Outcome]) -> dict:
    """Counts and GSR / TSR / CR of a list of attempts (NaN where a denominator is 0)."""
    counted = [o for o in outcomes if o.valid]
    n_attempts = len(counted)
    n_grasped = sum(o.grasp_success for o in counted)
    n_thrown = sum(o.thrown for o in counted)
    n_hits = sum(o.throw_success for o in counted)
    return {
        "attempts": n_attempts, "grasps": n_grasped, "throws": n_thrown, "hits": n_hits,
        "invalid": len(outcomes) - n_attempts,
        "gsr": _ratio(n_grasped, n_attempts),
        "tsr": _ratio(n_hits, n_thrown),
        "cr": _ratio(n_hits, n_attempts),
    }


def _ratio(num: int, den: int) -> float:
    return num / den if den else math.nan


def mean_std(values: list[float]) -> dict:
    """{"mean", "std"} over rounds: NaN rounds skipped, sample std (0 with one round)."""
    finite = np.array([v for v in values if not math.isnan(v)], float)
    if finite.size == 0:
        return {"mean": math.nan, "std": math.nan}
    std = float(finite.std(ddof=1)) if finite.size > 1 else 0.0
    return {"mean": float(finite.mean()), "std": std}


Z95 = 1.959963984540054  # the standard normal's 97.5 % point


def wilson_interval(successes: int, n: int, z: float = Z95) -> list[float]:
    """The Wilson score interval [lo, hi] of a rate (95 % by default); [NaN, NaN] for n = 0."""
    if n == 0:
        return [math.nan, math.nan]
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [max(0.0, centre - half), min(1.0, centre + half)]


def difference_interval(a: int, n_a: int, b: int, n_b: int, z: float = Z95) -> list[float]:
    """Newcombe's interval [lo, hi] of the difference of two rates a/n_a - b/n_b, from each
    one's Wilson interval (Newcombe 1998, method 10; 95 % by default)."""
    if n_a == 0 or n_b == 0:
        return [math.nan, math.nan]
    p, q = a / n_a, b / n_b
    (l1, u1), (l2, u2) = wilson_interval(a, n_a, z), wilson_interval(b, n_b, z)
    return [p - q - math.sqrt((p - l1) ** 2 + (u2 - q) ** 2), p - q + math.sqrt((u1 - p) ** 2 + (q - l2) ** 2)]


RATE_COUNTS = {"gsr": ("grasps", "attempts"), "tsr": ("hits", "throws"), "cr": ("hits", "attempts")}


def mean_shift(before: list[float], after: list[float], confidence: float = 0.95) -> dict:
    """mean(after) - mean(before) with its Welch t interval (unequal variances; scipy), and
    whether the interval excludes zero (`holds`); NaN with fewer than two values on a side."""
    from scipy import stats

    a, b = np.asarray(before, float), np.asarray(after, float)
    out = {"before": float(a.mean()) if len(a) else math.nan, "after": float(b.mean()) if len(b) else math.nan,
           "n_before": int(len(a)), "n_after": int(len(b)), "diff": math.nan, "ci95": [math.nan, math.nan],
           "holds": False}
    if len(a) < 2 or len(b) < 2:
        return out
    interval = stats.ttest_ind(b, a, equal_var=False).confidence_interval(confidence)
    lo, hi = float(interval.low), float(interval.high)
    out.update(diff=float(b.mean() - a.mean()), ci95=[lo, hi], holds=bool(lo > 0 or hi < 0))
    return out


def summarize(outcomes: list[Outcome]) -> dict:
    """The metrics of an evaluation: rates per round, their mean and spread, rows per object
    (and the totals, from which a rate's interval follows: `wilson_interval`)."""
    rounds = sorted({o.round for o in outcomes})
    per_round = [dict(rates([o for o in outcomes if o.round == r]), round=r) for r in rounds]
    totals = rates(outcomes)
    summary = {name: mean_std([row[name] for row in per_round]) for name in ("gsr", "tsr", "cr")}
    summary["per_round"] = per_round
    summary["totals"] = totals
    summary["per_object"] = per_object(outcomes)
    return summary


def per_object(outcomes: list[Outcome]) -> dict:
    """Pooled over rounds, per grasped object: throws, TSR, landing error, grasp offset.

    Failed grasps have no object (the gripper closed on nothing), so GSR per object is not
    defined; what an object's row holds is how its throws went."""
    rows = {}
    for name in sorted({o.object for o in outcomes if o.object}):
        mine = [o for o in outcomes if o.valid and o.object == name]
        thrown = [o for o in mine if o.thrown]
        errors = [o.landing_error for o in thrown if not math.isnan(o.landing_error)]
        offsets = [o.grasp_offset_from_com for o in mine if not math.isnan(o.grasp_offset_from_com)]
        rows[name] = {
            "grasps": len(mine), "throws": len(thrown), "hits": sum(o.throw_success for o in thrown),
            "tsr": _ratio(sum(o.throw_success for o in thrown), len(thrown)),
            "median_landing_error": float(np.median(errors)) if errors else math.nan,
            "mean_grasp_offset_from_com": float(np.mean(offsets)) if offsets else math.nan,
            "overspeed_throws": sum(o.overspeed for o in thrown),
        }
    return rows
