"""Build a grasp-throw policy by type, or load a trained one from its checkpoint directory."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from cgtl_lr.policies.base import GraspThrowPolicy
from cgtl_lr.policies.scripted import MAX_SPEED_NOISE, THROW_REFERENCES, HeuristicPolicy, RandomPolicy
from cgtl_lr.sim.config import GraspConfig
from cgtl_lr.utils.precision import check_precision

SCRIPTED = {"heuristic": HeuristicPolicy, "random": RandomPolicy}


@dataclass
class PolicyChoice:
    """`--policy.*` of the commands that run a policy (cgtl-record, cgtl-eval)."""

    type: str = "heuristic"  # heuristic | random (no training), or the type of a trained one
    path: str | None = None  # a trained policy checkpoint (save_pretrained directory)
    device: str = "cpu"
    # A trained policy's arithmetic, overriding its checkpoint's: auto | fp32 | bf16
    # (cgtl_lr/utils/precision.py; auto = bfloat16 where the device has it natively)
    precision: str | None = None
    # A trained policy's throw reference, overriding its checkpoint's: from the held object's
    # centre (true) or from the tool point, the paper's (false); CGTLConfig.throw_lever
    throw_lever: bool | None = None
    # A trained policy's LTR aim height, overriding its checkpoint's: floor | object_centre
    # (CGTLConfig.aim_height)
    aim_height: str | None = None
    # A trained policy's LTR aim past the compartment's centre [m], overriding its checkpoint's
    # (CGTLConfig.aim_beyond)
    aim_beyond: float | None = None
    # A trained policy's views of each re-ranked grasp, overriding its checkpoint's: 2 | 4
    # (CGTLConfig.grasp_rerank_views)
    grasp_rerank_views: int | None = None
    # The heuristic's grasp exploration, for recording data to learn grasps from (shares of
    # attempts; scripted.HeuristicPolicy): a random pixel of the object and a random rotation,
    # a random rotation at its usual pixel, and extra pixel jitter around the object's middle.
    explore_random: float = 0.0
    explore_rotation: float = 0.0
    explore_jitter_px: float = 0.0
    # The heuristic's throw (scripted.HeuristicPolicy): its reference v_r (ideal | ltr |
    # true_k; ltr reads ARE-Net from are_net_path, true_k is simulator-only) and a uniform
    # compensation in [-speed_noise, speed_noise] m/s around it, for data that teaches throwing.
    speed_noise: float = 0.0
    throw_reference: str = "ideal"
    are_net_path: str | None = None

    def validate(self) -> None:
        """The throw flags' values, before anything is recorded or evaluated."""
        if self.precision is not None:
            check_precision(self.precision, "policy.precision")
        if self.aim_height is not None:
            from cgtl_lr.policies.cgtl.configuration_cgtl import AIM_HEIGHTS

            if self.aim_height not in AIM_HEIGHTS:
                raise ValueError(f"policy.aim_height: expected one of {list(AIM_HEIGHTS)}, got {self.aim_height!r}")
        if self.aim_beyond is not None:
            from cgtl_lr.policies.cgtl.configuration_cgtl import MAX_AIM_BEYOND

            if not (isinstance(self.aim_beyond, (int, float)) and abs(self.aim_beyond) <= MAX_AIM_BEYOND):
                raise ValueError(f"policy.aim_beyond: expected metres in [-{MAX_AIM_BEYOND:g}, "
                                 f"{MAX_AIM_BEYOND:g}] (within half a compartment), got {self.aim_beyond!r}")
        if self.grasp_rerank_views is not None:
            from cgtl_lr.policies.cgtl.configuration_cgtl import RERANK_VIEWS

            if self.grasp_rerank_views not in RERANK_VIEWS:
                raise ValueError(f"policy.grasp_rerank_views: expected one of {list(RERANK_VIEWS)}, "
                                 f"got {self.grasp_rerank_views!r}")
        if not (isinstance(self.speed_noise, (int, float)) and 0.0 <= self.speed_noise <= MAX_SPEED_NOISE):
            raise ValueError(f"policy.speed_noise: expected a half-width in m/s in [0, "
                             f"{MAX_SPEED_NOISE:g}], got {self.speed_noise!r}")
        if self.throw_reference not in THROW_REFERENCES:
            raise ValueError(f"policy.throw_reference: expected one of {list(THROW_REFERENCES)}, "
                             f"got {self.throw_reference!r}")
        if self.throw_reference == "ltr":
            if not self.are_net_path:
                raise ValueError("policy.are_net_path: --policy.throw_reference=ltr needs an ARE-Net "
                                 "checkpoint directory (cgtl-train --config policies/are_net.yaml)")
            if not (Path(self.are_net_path) / "config.json").is_file():
                raise FileNotFoundError(f"policy.are_net_path: expected an ARE-Net checkpoint directory "
                                        f"with config.json, got {self.are_net_path}")


def _trained_policy_classes() -> dict:
    """Trained policy types (lerobot PreTrainedPolicy subclasses) by their config type."""
    from cgtl_lr.policies import registry

    return registry.trained_policy_classes()


def make_policy(choice: PolicyChoice | None = None, *, seed: int | None = None,
                rotations: int = GraspConfig.rotations) -> GraspThrowPolicy:
    """The policy `--policy.*` describes: a trained checkpoint, or a scripted one."""
    choice = choice or PolicyChoice()
    choice.validate()
    if choice.path:
        return load_trained_policy(choice.path, device=choice.device, precision=choice.precision,
                                   throw_lever=choice.throw_lever, aim_height=choice.aim_height,
                                   aim_beyond=choice.aim_beyond, grasp_rerank_views=choice.grasp_rerank_views)
    policy_type = choice.type
    if policy_type == "heuristic":
        return HeuristicPolicy(rotations=rotations, seed=seed, explore_random=choice.explore_random,
                               explore_rotation=choice.explore_rotation,
                               explore_jitter_px=choice.explore_jitter_px,
                               speed_noise=choice.speed_noise, throw_reference=choice.throw_reference,
                               ltr=load_throw_reference(choice))
    if policy_type in SCRIPTED:
        return SCRIPTED[policy_type](rotations=rotations, seed=seed)
    trained = sorted(_trained_policy_classes())
    raise ValueError(
        f"policy.type: expected one of {sorted(SCRIPTED)} (no training needed) or, with "
        f"--policy.path=CHECKPOINT, a trained policy {trained}; got {policy_type!r}")


def load_throw_reference(choice: PolicyChoice):
    """LTR from `--policy.are_net_path` when `--policy.throw_reference=ltr` (else None)."""
    if choice.throw_reference != "ltr":
        return None
    choice.validate()
    path = Path(choice.are_net_path)
    from cgtl_lr.policies.are_net.modeling_are_net import AreNetPolicy
    from cgtl_lr.policies.ltr import LearnedThrowReference

    are_net = AreNetPolicy.from_pretrained(str(path))
    are_net.to(choice.device)
    are_net.eval()
    return LearnedThrowReference(are_net)


def load_trained_policy(path: str | Path, device: str = "cpu", precision: str | None = None,
                        throw_lever: bool | None = None,
                        aim_height: str | None = None, aim_beyond: float | None = None,
                        grasp_rerank_views: int | None = None) -> GraspThrowPolicy:
    """A policy saved with `save_pretrained` (a directory holding config.json and weights);
    `precision` (auto | fp32 | bf16), `throw_lever`, `aim_height`, `aim_beyond` and
    `grasp_rerank_views` override the checkpoint's where its config has them."""
    path = Path(path)
    config_file = path / "config.json"
    if not config_file.is_file():
        raise FileNotFoundError(f"policy.path: expected a checkpoint directory with config.json, got {path}")
    policy_type = json.loads(config_file.read_text()).get("type")
    classes = _trained_policy_classes()
    if policy_type not in classes:
        raise ValueError(f"policy.path: {config_file} has type {policy_type!r}; known trained "
                         f"policy types: {sorted(classes)}")
    cls = classes[policy_type]
    config = None
    overrides = {k: v for k, v in (("precision", precision), ("throw_lever", throw_lever),
                                   ("aim_height", aim_height), ("aim_beyond", aim_beyond),
                                   ("grasp_rerank_views", grasp_rerank_views))
                 if v is not None and hasattr(cls.config_class, k)}
    if overrides:
        from lerobot.configs.policies import PreTrainedConfig

        config = PreTrainedConfig.from_pretrained(str(path))
        for key, value in overrides.items():
            setattr(config, key, value)
    policy = cls.from_pretrained(str(path), config=config)
    policy.to(device)
    policy.eval()
    return policy
