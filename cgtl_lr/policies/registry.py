"""Trained grasp-throw policy types, each a lerobot PreTrainedPolicy registered by its config type.

Imported lazily: torch and the networks load only when a trained policy is asked for.
"""

from __future__ import annotations


def trained_policy_classes() -> dict:
    from cgtl_lr.policies.cgtl import POLICY_CLASSES

    return dict(POLICY_CLASSES)
