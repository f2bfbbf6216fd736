"""The reward every compensation would have earned on a recorded throw (counterfactual targets).

One throw shows how far its object flew at its speed: PE-AD with the throw's own k (k-effective
from the touch-down, `cgtl_lr.rollout.hindsight`) says how far it would have flown at any other
speed from the same release, and the lateral error does not depend on the speed. So a throw
thrown with reference v_r + v_c_i supervises every channel j of MTC-Net's Q_t at its grasp pixel:

    x_j = landing_distance(s(v_r + v_c_j), alpha, y, m, k_eff)   (where the flight crosses the
                                                                  target's height)
    d_j = sqrt((x_j - x)^2 + lateral^2)                           (Eq. 15's landing distance)
    r_j = exp(-d_j / sigma)                                       (the throw reward)

with x the target's distance from the release point, y the height of the throw's own
touch-down from it (`RewardConfig.counterfactual_height` "touchdown", the default; "target":
the target's height, the compartment's floor) and s(.) the arm's speed
limit (a throw that was capped at the UR3's fastest caps every faster one there too). With
gamma_throw = 0 (each throw one decision) r_j is the Double-DQN target of channel j.
"""

from __future__ import annotations

import math

import numpy as np

from cgtl_lr.datasets.rewards import RewardConfig, throw_performance
from cgtl_lr.physics import held_release, landing_distance
from cgtl_lr.rollout.attempt import Attempt
from cgtl_lr.rollout.hindsight import throw_labels


def counterfactual_rewards(attempt: Attempt, speeds, rewards: RewardConfig) -> np.ndarray | None:
    """r_t of throwing `attempt`'s object at each commanded speed of `speeds` (K,) [m/s] from
    the same release, toward the same target; None when the throw tells nothing (no touch-down,
    or no drag coefficient explains it)."""
    if not attempt.thrown:
        return None
    t = attempt.throw_outcome
    labels = throw_labels(t.executed_speed, t.release_position, attempt.release_angle, attempt.mass,
                          t.touchdown_position, attempt.target, lever_offset=t.lever_offset,
                          lever_velocity=t.lever_velocity)
    k = float(labels.k_effective)
    if not (math.isfinite(k) and math.isfinite(float(labels.lateral_error))):
        return None
    speeds = np.asarray(speeds, float)
    executed = np.minimum(speeds, t.executed_speed) if t.overspeed else speeds
    # the held object's centre's flight (held_release; the tool point's where the lever is unknown)
    distance, height, angle, factor = held_release(t.release_distance, t.release_height, attempt.release_angle,
                                                   t.lever_offset, t.lever_velocity)
    if rewards.counterfactual_height == "touchdown":  # the flight judged where it ended, not at the floor
        height = height + float(t.touchdown_position[2] - attempt.target[2])
    x = landing_distance(np.maximum(executed * factor, 1e-3), angle, height, max(attempt.mass, 1e-3), k)
    d = np.hypot(np.asarray(x, float) - distance, float(labels.lateral_error))
    # (a speed too slow to reach the target's height lands nowhere: NaN, reward 0)
    return np.array([throw_performance(float(di), rewards) for di in np.atleast_1d(d)], np.float32)
