"""Rewards stored in a dataset: the grasp agent's r_g (paper Eq. 14) and the throw's r_t.

The paper's Eq. 15 gives the landing distance d, which is a cost. The throw performance is
r_t = exp(-d / sigma): 1 for a landing on the target, 1/e at sigma (default 5 cm, about half a
compartment), and 0 when no landing was seen. r_g = r_0 + w * r_t after a successful grasp,
0 otherwise. Learners may recompute both from `complementary_info.landing_error` with their
own weights (cgtl_lr keeps the raw distance for that reason).

A recorded throw was thrown at the recorder's speed, not the learner's: its landing says as much
about the speed the recorder explored as about the grasp. With `hindsight_throw` the r_t in a
recorded throw's r_g is the one the learner's own throw reference v_r would have earned from
that grasp, by PE-AD with the throw's own k-bar from its touch-down
(`cgtl_lr.learning.counterfactual`): how throwable the grasp is, not how lucky the speed was.
Online throws, the learner's own, keep their measured r_t, and the recorder stores the measured
one. Off by default (the paper's r_t): CGTL's grasps sat nearer the centre of mass with it and
threw a little better, but grasped less often, and the completion rate did not rise
(policies/README.md, "Throw performance").
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class RewardConfig:
    grasp_reward: float = 1.0  # r_0, the primary reward of a successful grasp
    throw_weight: float = 1.0  # w, the weight of the throw performance in r_g
    distance_scale: float = 0.05  # sigma [m] of r_t = exp(-d / sigma)
    include_throw: bool = True  # False gives CGTL-minus's grasp reward (no throw term)
    # r_t in a recorded throw's r_g: what the learner's reference v_r would have earned in
    # hindsight (true), or the recorded speed's measured r_t (false, the paper's)
    hindsight_throw: bool = False
    # where a counterfactual throw (cgtl_lr.learning.counterfactual) is judged: at the height
    # the object's centre had when it first touched down ("touchdown", since 2026-12-25: an
    # object comes down on its side, above the floor, so its flight ends that much short of the
    # floor crossing), or where its flight crosses the target's height ("target", the floor)
    counterfactual_height: str = "touchdown"


COUNTERFACTUAL_HEIGHTS = ("target", "touchdown")  # RewardConfig.counterfactual_height


def throw_performance(landing_error: float, cfg: RewardConfig) -> float:
    """r_t in [0, 1] from the landing distance d [m] (NaN: not detected -> 0)."""
    if landing_error is None or not math.isfinite(landing_error):
        return 0.0
    return math.exp(-max(0.0, landing_error) / cfg.distance_scale)


def grasp_reward(grasp_success: bool, throw_reward: float, cfg: RewardConfig) -> float:
    """r_g of Eq. 14."""
    if not grasp_success:
        return 0.0
    return cfg.grasp_reward + (cfg.throw_weight * throw_reward if cfg.include_throw else 0.0)
