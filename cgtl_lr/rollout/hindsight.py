"""What every throw teaches, from what the cell measured: k-bar, signed errors, hindsight speed.

A throw released at speed v from r toward the target and first arriving at the box at the
touch-down point p is explained by PE-AD with one drag coefficient k-bar (Eqs. 5-6 solved for
k, in the vertical plane of the throw). With it:

- the signed range error: where that flight crosses the target's height, minus the target's
  distance (+ beyond the target, - short of it), along the throw;
- the lateral error: the touch-down's offset from the throw line (+ to the left, seen from r);
- the hindsight speed: the release speed that would have reached the target with that k-bar
  (the speed that, thrown the same way, lands on the target).

A touch-down beyond the drag-free parabola of v (no k >= 0 explains it) counts as k = 0 for
the range error and the hindsight speed; a k-bar above `PLAUSIBLE_K_MAX` (the touch-down seen
is not where the free flight ended) explains nothing. Everything is vectorised: the recorder
labels one throw, the learners whole dataset columns, with the same function.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cgtl_lr.physics import NoSolution, drag_coefficient_with_reason, landing_distance, release_speed
from cgtl_lr.physics.lever import held_release, known_lever

PLAUSIBLE_K_MAX = 0.25  # N s/m: 2.5x the paper's largest k; a larger k-bar is a bad touch-down


@dataclass
class ThrowLabels:
    k_bar: np.ndarray  # N s/m, NaN where no k in [0, PLAUSIBLE_K_MAX] explains the touch-down
    reason: np.ndarray  # NoSolution code of the k-bar solve (OK, FARTHER_THAN_DRAG_FREE, ...)
    k_effective: np.ndarray  # k-bar, 0 where it flew farther than drag-free, else NaN
    range_error: np.ndarray  # m, signed along the throw at the target's height
    lateral_error: np.ndarray  # m, + left of the throw line
    hindsight_speed: np.ndarray  # m/s that would have reached the target


def throw_labels(speed, release_position, angle, mass, touchdown, target,
                 max_k: float = PLAUSIBLE_K_MAX, lever_offset=None, lever_velocity=None) -> ThrowLabels:
    """The labels of throws (arrays broadcast; positions (..., 3) in the robot frame).

    `speed` is the executed release speed, `angle` the release elevation [rad], `mass` the
    measured mass [kg], `touchdown` the detected touch-down point (NaN: none seen), `target`
    the target landing point. With `lever_offset` / `lever_velocity` (..., 3) (where the held
    object's centre left, `cgtl_lr.physics.held_release`; NaN: unknown) the flight is the
    centre's: from r + lever_offset, at the centre's speed and elevation; the hindsight speed
    stays the tool's (what the arm is told).
    """
    speed, angle, mass = (np.asarray(x, float) for x in (speed, angle, mass))
    release, touchdown, target = (np.asarray(x, float) for x in (release_position, touchdown, target))
    to_target = target[..., :2] - release[..., :2]
    with np.errstate(invalid="ignore", divide="ignore"):
        along = to_target / np.linalg.norm(to_target, axis=-1)[..., None]
    left = np.stack([-along[..., 1], along[..., 0]], axis=-1)
    factor = 1.0
    if lever_offset is not None:
        o, _, _ = known_lever(lever_offset, lever_velocity)
        _, _, angle, factor = held_release(0.0, 0.0, angle, lever_offset, lever_velocity)
        speed = speed * factor
        release = release + np.concatenate([o[..., :1] * along + o[..., 1:2] * left, o[..., 2:]], axis=-1)
        to_target = target[..., :2] - release[..., :2]
    target_distance = np.sum(to_target * along, axis=-1)
    offset = touchdown[..., :2] - release[..., :2]
    distance = np.sum(offset * along, axis=-1)
    lateral = np.sum(offset * left, axis=-1)
    height = touchdown[..., 2] - release[..., 2]
    target_height = target[..., 2] - release[..., 2]
    k, reason = drag_coefficient_with_reason(speed, distance, height, mass, angle)
    k, reason = np.asarray(k, float), np.asarray(reason)
    plausible = np.isfinite(k) & (k <= max_k)
    k_bar = np.where(plausible, k, np.nan)
    farther = reason == NoSolution.FARTHER_THAN_DRAG_FREE
    k_eff = np.where(plausible, k, np.where(farther, 0.0, np.nan))
    with np.errstate(invalid="ignore"):
        crossing = landing_distance(speed, angle, target_height, mass, np.where(np.isfinite(k_eff), k_eff, 0.0))
        range_error = np.where(np.isfinite(k_eff), np.asarray(crossing, float) - target_distance, np.nan)
        hindsight = release_speed(target_distance, target_height, np.maximum(mass, 1e-3),
                                  np.where(np.isfinite(k_eff), k_eff, 0.0), angle) / factor
    hindsight = np.where(np.isfinite(k_eff), np.asarray(hindsight, float), np.nan)
    return ThrowLabels(k_bar, reason, k_eff, range_error, lateral, hindsight)
