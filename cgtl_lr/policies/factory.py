"""Build a grasp-throw policy by type, or load a trained one from its checkpoint directory."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from cgtl_lr.policies.base import GraspThrowPolicy
from cgtl_lr.policies.scripted import HeuristicPolicy, RandomPolicy
from cgtl_lr.sim.config import GraspConfig

SCRIPTED = {"heuristic": HeuristicPolicy, "random": RandomPolicy}


@dataclass
class PolicyChoice:
    """`--policy.*` of the commands that run a policy (cgtl-record, cgtl-eval)."""

    type: str = "heuristic"  # heuristic | random (no training), or the type of a trained one
    path: str | None = None  # a trained policy checkpoint (save_pretrained directory)
    device: str = "cpu"
    # The heuristic's grasp exploration, for recording data to learn grasps from (shares of
    # attempts; scripted.HeuristicPolicy): a random pixel of the object and a random rotation,
    # a random rotation at its usual pixel, and extra pixel jitter around the object's middle.
    explore_random: float = 0.0
    explore_rotation: float = 0.0
    explore_jitter_px: float = 0.0


def _trained_policy_classes() -> dict:
    """Trained policy types (lerobot PreTrainedPolicy subclasses) by their config type."""
    from cgtl_lr.policies import registry

    return registry.trained_policy_classes()


def make_policy(choice: PolicyChoice | None = None, *, seed: int | None = None,
                rotations: int = GraspConfig.rotations) -> GraspThrowPolicy:
    """The policy `--policy.*` describes: a trained checkpoint, or a scripted one."""
    choice = choice or PolicyChoice()
    if choice.path:
        return load_trained_policy(choice.path, device=choice.device)
    policy_type = choice.type
    if policy_type == "heuristic":
        return HeuristicPolicy(rotations=rotations, seed=seed, explore_random=choice.explore_random,
                               explore_rotation=choice.explore_rotation,
                               explore_jitter_px=choice.explore_jitter_px)
    if policy_type in SCRIPTED:
        return SCRIPTED[policy_type](rotations=rotations, seed=seed)
    trained = sorted(_trained_policy_classes())
    raise ValueError(
        f"policy.type: expected one of {sorted(SCRIPTED)} (no training needed) or, with "
        f"--policy.path=CHECKPOINT, a trained policy {trained}; got {policy_type!r}")


def load_trained_policy(path: str | Path, device: str = "cpu") -> GraspThrowPolicy:
    """A policy saved with `save_pretrained` (a directory holding config.json and weights)."""
    path = Path(path)
    config_file = path / "config.json"
    if not config_file.is_file():
        raise FileNotFoundError(f"policy.path: expected a checkpoint directory with config.json, got {path}")
    policy_type = json.loads(config_file.read_text()).get("type")
    classes = _trained_policy_classes()
    if policy_type not in classes:
        raise ValueError(f"policy.path: {config_file} has type {policy_type!r}; known trained "
                         f"policy types: {sorted(classes)}")
    policy = classes[policy_type].from_pretrained(str(path))
    policy.to(device)
    policy.eval()
    return policy
