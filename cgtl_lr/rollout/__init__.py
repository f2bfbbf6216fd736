"""The attempt loop: one attempt (grasp, then throw) as one typed record, and bin sessions."""

from cgtl_lr.rollout.attempt import (Attempt, GraspDecision, GraspOutcome, SimTruth, ThrowDecision,
                                     ThrowOutcome, run_attempt)
from cgtl_lr.rollout.session import run_session

__all__ = ["Attempt", "GraspDecision", "GraspOutcome", "SimTruth", "ThrowDecision", "ThrowOutcome",
           "run_attempt", "run_session"]
