"""Evaluation: the paper's GSR / TSR / CR of a policy on seen or unseen objects and box positions."""

from cgtl_lr.evaluation.metrics import Outcome, mean_std, rates, summarize
from cgtl_lr.evaluation.runner import EvalConfig, evaluate
from cgtl_lr.evaluation.splits import SPLITS, make_split

__all__ = ["SPLITS", "EvalConfig", "Outcome", "evaluate", "make_split", "mean_std", "rates", "summarize"]
