"""ARE-Net configuration (a lerobot PreTrainedConfig, registered as `are_net`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature

from cgtl_lr.datasets import schema as S
from cgtl_lr.policies.config_common import SingleStepAdamPolicy
from cgtl_lr.rollout.hindsight import PLAUSIBLE_K_MAX


@PreTrainedConfig.register_subclass("are_net")
@dataclass
class AreNetConfig(SingleStepAdamPolicy, PreTrainedConfig):
    """ARE-Net: colour + depth encoders to 7 x 7, the mass tiled to 7 x 7, a fusion module and
    a decoder to an ARC-map, one air-resistance coefficient k per heightmap pixel."""

    backbone: str = "resnet18"  # the paper uses resnet50; resnet18 is the CPU default
    pretrained_backbone_weights: str | None = None  # a local torchvision state-dict file
    image_size: int = 224
    # Heightmaps are resized to this for the encoders: 112 px is a quarter of 224's encoder
    # pixels, for the < 50 ms decision target (benchmarks/bench_policy.py; README, ARE-Net)
    encoder_resolution: int = 112
    fusion_channels: int = 256
    mass_shortcut: bool = True  # the mass also enters the ARC-map's logits directly (ours)
    mass_scale: float = 0.1  # kg: the mass enters the network as m / mass_scale
    depth_scale: float = 0.1  # m: heights enter as h / depth_scale
    # N s/m: the ARC-map is k_max * sigmoid(logits), so 0 <= k <= k_max; labels above it are left out
    k_max: float = PLAUSIBLE_K_MAX
    smooth_l1_delta: float = 0.01  # delta of Eq. 8 [N s/m, per mass_scale of mass with loss_per_mass]
    # Eq. 8 on k / (m / mass_scale) instead of k (ours): the error that moves the landing;
    # masses below loss_min_mass_ratio * mass_scale count as that (no division by ~0)
    loss_per_mass: bool = True
    loss_min_mass_ratio: float = 0.05
    grasp_patch_radius: int = 6  # px: where k is read when no mask is known (around the grasp)

    # Optimisation (paper III-D): Adam at 1e-3 with learning-rate decay and gradient clipping.
    optimizer_lr: float = 1e-3
    optimizer_weight_decay: float = 0.0
    grad_clip_norm: float = 1.0
    lr_decay: float = 0.999  # per step
    device: str | None = "cpu"

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {"VISUAL": NormalizationMode.IDENTITY,
                                 "STATE": NormalizationMode.IDENTITY})

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.input_features:
            size = self.image_size
            self.input_features = {
                S.COLOR: PolicyFeature(type=FeatureType.VISUAL, shape=(3, size, size)),
                S.DEPTH: PolicyFeature(type=FeatureType.VISUAL, shape=(1, size, size)),
                S.MASS: PolicyFeature(type=FeatureType.STATE, shape=(1,)),
            }
        if not self.output_features:
            self.output_features = {"arc_map": PolicyFeature(type=FeatureType.ACTION,
                                                             shape=(1, self.image_size, self.image_size))}


    def validate_features(self) -> None:
        for key in (S.COLOR, S.DEPTH, S.MASS):
            if key not in self.input_features:
                raise ValueError(f"are_net input_features: expected {key}")
