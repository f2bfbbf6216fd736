"""The paper's three rates (Eqs. 16-18) from per-attempt outcomes.

    GSR = M_g / N_g   successful grasps over all grasps
    TSR = M_T / M_a   throws into the target compartment over all throws (one per held object)
    CR  = M_T / N_a   throws into the target compartment over all attempts

An attempt whose physics diverged is not counted in any of them (a real cell would repeat it).
The success of a throw is the paper's: the landing the box camera's image difference detects.
In the simulator the truth is known beside it (`throw_truth`): where the object first came
down and where it came to rest, so an evaluation says how much of TSR the aim loses, how much
a bounce out of the right compartment, and how often the detector disagrees with the truth.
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
    # m, how far the held object's centre left ahead of the release point along the throw (the
    # throw's lever_offset[0], measured from the wrist's torque): + throws farther per m/s
    lever_forward: float = math.nan
    speed: float = math.nan  # executed release speed [m/s]
    # what the policy commanded: its throw reference v_r and its compensation v_c [m/s] (the
    # request is v_r + v_c; v_c = 0 without a compensation network)
    reference_speed: float = math.nan
    compensation_speed: float = math.nan
    overspeed: bool = False  # the request exceeded what the UR3's joint speeds allow
    target_compartment: int = -1
    landing_compartment: int = -1  # where the detector saw it land (-1: no compartment)
    # Simulator truth (TRUTH_UNKNOWN without it; -1: not over a compartment's inner area): the
    # compartment under the object's centre of mass at its first contact, and where it rested.
    touchdown_compartment: int = -2
    rest_compartment: int = -2
    # Simulator truth, in the box's frame from the target compartment's centre [m] (NaN without
    # it): where the centre of mass was at the first contact (dx along the box's columns, dy
    # along its rows, away from the robot) and where it rested (dz: height above the floor).
    touchdown_dx: float = math.nan
    touchdown_dy: float = math.nan
    rest_dx: float = math.nan
    rest_dy: float = math.nan
    rest_dz: float = math.nan

    def as_row(self) -> dict:
        return asdict(self)


TRUTH_UNKNOWN = -2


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
    truth = throw_truth(outcomes)
    if truth is not None:
        summary["throw_truth"] = truth
    return summary


def throw_truth(outcomes: list[Outcome]) -> dict | None:
    """Where the throws went by the simulator's truth, pooled over rounds (None without it):
    shares of the throws whose object first came down over the target compartment
    (`touchdown_in_target`: the aim), rested in it (`rest_in_target`), came down over it but
    rested elsewhere (`bounced_out`), and whose detected compartment is the one it rested in
    (`detector_agrees`), each with its Wilson 95 % interval."""
    thrown = [o for o in outcomes if o.valid and o.thrown and o.rest_compartment != TRUTH_UNKNOWN
              and o.touchdown_compartment != TRUTH_UNKNOWN]
    if not thrown:
        return None
    counts = {
        "touchdown_in_target": sum(o.touchdown_compartment == o.target_compartment for o in thrown),
        "rest_in_target": sum(o.rest_compartment == o.target_compartment for o in thrown),
        "bounced_out": sum(o.touchdown_compartment == o.target_compartment != o.rest_compartment
                           for o in thrown),
        "detector_agrees": sum(o.landing_compartment == o.rest_compartment for o in thrown),
    }
    n = len(thrown)
    out = {"throws": n, **{k: {"rate": c / n, "count": c, "ci95": wilson_interval(c, n)}
                           for k, c in counts.items()}}
    missed = [o for o in thrown if o.touchdown_compartment != o.target_compartment]
    bounced = [o for o in thrown if o.touchdown_compartment == o.target_compartment != o.rest_compartment]
    out["misses"] = offset_directions([(o.touchdown_dx, o.touchdown_dy) for o in missed])
    out["bounce_outs"] = offset_directions([(o.rest_dx, o.rest_dy) for o in bounced])
    touchdowns = np.array([(o.touchdown_dx, o.touchdown_dy) for o in thrown], float)
    finite = touchdowns[np.all(np.isfinite(touchdowns), axis=1)]
    out["median_touchdown_offset"] = np.median(finite, axis=0).tolist() if len(finite) else [math.nan] * 2
    return out


def offset_directions(offsets) -> dict:
    """How many of these (dx, dy) offsets from a compartment's centre lie mostly beyond it
    (`long`: dy > |dx|), short of it (`short`: -dy > |dx|), to a side (`side`), or are unknown."""
    counts = {"long": 0, "short": 0, "side": 0, "unknown": 0}
    for dx, dy in offsets:
        if not (math.isfinite(dx) and math.isfinite(dy)):
            counts["unknown"] += 1
        elif abs(dy) > abs(dx):
            counts["long" if dy > 0 else "short"] += 1
        else:
            counts["side"] += 1
    return counts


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
