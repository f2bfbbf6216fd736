"""One grasp-throw attempt of a policy in the Gymnasium env: the loop the recorder, online
training and evaluation share.

An attempt is the env's two steps: a grasp, then — only when the wrist weighed something — a
throw. The throw sees what a real cell's throw agent sees: the heightmaps taken before the
grasp, the measured mass and wrench, and the grasped object's mask (heightmap difference).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from cgtl_lr.sim.simulator import InvalidAction

logger = logging.getLogger(__name__)


@dataclass
class AttemptStep:
    observation: dict  # what the grasp saw
    decision: Any  # the policy's GraspDecision
    grasp: Any  # GraspResult, or None when the policy asked for an impossible grasp
    throw_decision: Any  # ThrowDecision, or None without a successful grasp
    throw: Any  # ThrowResult, or None
    next_observation: dict
    terminated: bool
    truncated: bool
    valid: bool  # False: the physics diverged; the attempt counts as nothing

    @property
    def grasp_success(self) -> bool:
        return self.grasp is not None and bool(self.grasp.success)

    @property
    def throw_success(self) -> bool:
        return self.throw is not None and bool(self.throw.success)


def run_attempt(env, policy, observation: dict) -> AttemptStep:
    """Ask `policy` for a grasp (and a throw when it holds something) and execute them."""
    decision = policy.choose_grasp(observation)
    action = {"grasp_pixel": np.asarray(decision.pixel), "rotation": decision.rotation}
    try:
        after, _, terminated, truncated, info = env.step(action)
    except InvalidAction as exc:  # a policy asked for an impossible grasp: a failed one
        logger.warning("invalid grasp from the policy (%s); counted as a miss", exc)
        after, terminated, truncated = observation, False, False
        info = {"invalid": False, "grasp": None, "grasp_success": False}
    grasp, throw, throw_decision = info.get("grasp"), None, None
    valid = not info.get("invalid", False)
    following = after
    if valid and info.get("grasp_success"):
        throw_obs = dict(after, grasp_mask=grasp.object_mask)
        throw_decision = policy.choose_throw(throw_obs, decision, env.throw_geometry())
        following, _, terminated, truncated, info = env.step({"speed": [throw_decision.speed]})
        valid = not info.get("invalid", False)
        throw = info.get("throw") if valid else None
    return AttemptStep(observation, decision, grasp, throw_decision, throw, following,
                       bool(terminated), bool(truncated), valid)
