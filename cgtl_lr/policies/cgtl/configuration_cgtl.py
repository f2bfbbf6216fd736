"""Configurations of CGTL and the methods the paper compares it with (Tables I-IV).

Every method is the same two-agent machine with switches: which throw reference (LTR, the
ideal projectile, or none), whether MTC-Net compensates and what it sees (mass, the grasp
affordances Q_g, ARE-Net's image features), whether it shares G-Net's encoders, whether the
grasp reward carries the throw's performance, and whether the grasp agent keeps learning
online. Each method is its own registered lerobot config type (`--policy.type=cgtl_i`, ...).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.rewards import COUNTERFACTUAL_HEIGHTS, RewardConfig
from cgtl_lr.policies.config_common import SingleStepAdamPolicy
from cgtl_lr.sim.config import BinConfig, BoxConfig, GraspConfig
from cgtl_lr.utils.precision import check_precision

REFERENCES = ("ltr", "ipe", "none")
AIM_HEIGHTS = ("floor", "object_centre")  # CGTLConfig.aim_height
# CGTLConfig.grasp_rerank_views: the map's view and its mirror image; or those two and both of
# them turned half a turn (the same grasp for a two-finger gripper): the four views G-Net's
# patch augmentation trains on
RERANK_VIEWS = (2, 4)
MAX_AIM_BEYOND = BoxConfig.compartment_size / 2  # m, CGTLConfig.aim_beyond's bound


@PreTrainedConfig.register_subclass("cgtl")
@dataclass
class CGTLConfig(SingleStepAdamPolicy, PreTrainedConfig):
    """CGTL: G-Net grasps; LTR and MTC-Net throw; the throw's performance is in r_g and
    Q_g is in MTC-Net's input (paper Fig. 2)."""

    # --- networks (paper Figs. 3-4) -------------------------------------------------------
    # G-Net: fcn, a small fully convolutional net on rotated heightmaps that learns from
    # scratch on a CPU (grasp_fcn.py); or the paper's ResNet encoder-decoder: resnet18 |
    # resnet34 | resnet50 (pretrained weights from a local file; GPU presets).
    backbone: str = "fcn"
    pretrained_backbone_weights: str | None = None  # a local torchvision state-dict file
    grasp_resolution: int = 112  # fcn: pixels across the bin it computes at (2.5 mm a pixel)
    # fcn: channels of its quarter-resolution layers. 16 (2026-12-21, 2-vCPU AMD EPYC, float32):
    # a quarter of 32's operations (1.0 against 4.0 GFLOP a bin), the README's recipe trains in
    # 49 min against 64, and grasps about as well (GSR 80.9 / 75.2 % seen / unseen against
    # 82.9 / 75.6 on 2 x 10 x 50 attempts; policies/README.md)
    grasp_width: int = 16
    grasp_use_color: bool = False  # fcn: colour joins depth as input
    bin_wall_height: float = BinConfig.wall_height  # fcn: the walls beyond the heightmap [m]
    encoder_resolution: int = 224  # heightmaps are resized to this for the encoders (224: G_u is 7 x 7)
    image_size: int = 224  # heightmap size; Q_g and Q_t come out at this resolution
    rotations: int = GraspConfig.rotations  # channels of Q_g: the cell's grasp angles
    fusion_channels: int = 128
    # The depth heightmap joins G-Net's decoder at its 4x grid (not in the paper: a random-init
    # encoder on a CPU budget does not learn where the objects are; policies/README.md).
    decoder_depth_shortcut: bool = True

    # --- the throw agent ------------------------------------------------------------------
    reference: str = "ltr"  # v_r from: ltr (ARE-Net + PE-AD) | ipe (ideal projectile) | none
    compensation: bool = True  # MTC-Net adds v_c (False: ||v|| = v_r)
    # Discrete v_c values Q_t scores, evenly spaced over [-range, +range] m/s: 0.02 m/s apart
    # (about 2 cm of range) around LTR, whose recorded hindsight speeds lie within -0.07..+0.06
    # m/s of it for 80 % of the throws (0.05 m/s apart over +-0.5 until 2026-12-25; RPGT, whose
    # reference is the ideal projectile, keeps +-0.5: README, "Measured: four draws in the new
    # cell pooled")
    compensation_bins: int = 21
    compensation_range: float = 0.2
    speed_range: tuple[float, float] = (0.6, 2.4)  # m/s: the bins with reference none (v = v_c)
    mtc_uses_mass: bool = True
    # The mass also reaches Q_t directly (ours): a small MLP of log m adds one value per
    # compensation, zero at the start. Through the tiled mass channel alone MTC-Net gave every
    # object the same Q_t curve (the population's mean) after 1,500 + 600 updates.
    mtc_mass_shortcut: bool = True
    # LTR's k of the grasped object reaches Q_t too (ours): an MLP of log m and log k/m adds one
    # value per compensation. ARE-Net's features reach MTC-Net on a grid of 12.5 cm cells, and
    # the mass alone does not tell a sponge (11 g) from a paper ball (14 g), whose LTR throws
    # ask for -0.10 and 0 m/s (README, throw reference). With a mass and the LTR reference only.
    mtc_drag_shortcut: bool = True
    # The reference speed is the one that carries the held object's centre, not the tool point,
    # to the target (ours): an off-centre grasp leaves from elsewhere, faster or slower, as the
    # gripper turns during the throw (the robot's kinematics and the grasp mask's centroid;
    # cgtl_lr/physics/lever.py). False: the paper's, PE-AD from the tool point.
    throw_lever: bool = True
    # Where LTR's flight ends (ours): `floor`, the target on the compartment's floor (the
    # paper's), or `object_centre`, the height the held object's centre has when it lies there
    # (half its height in the heightmap before the grasp). ARE-Net's k̄ labels end at the
    # touch-down, where the detector puts the object's centre; a flight planned to the floor
    # with them comes down that much short.
    aim_height: str = "floor"
    # How far past the target compartment's centre LTR aims, along the throw [m] (ours; 0 is
    # the paper's centre). A touch-down just past the centre rests in the compartment more often
    # than one as far short of it: objects that land short tumble back out over the near wall
    # (README, "Aiming past the centre").
    aim_beyond: float = 0.0
    mtc_uses_grasp_affordance: bool = True  # Q_g into MTC-Net
    mtc_uses_are_features: bool = True  # ARE-Net's image features k_u into MTC-Net
    shared_encoders: bool = True  # MTC-Net reuses G-Net's (frozen) encoders; False: CGTL-I

    # --- rewards (Eqs. 14-15): the recorder's RewardConfig, applied to each recorded attempt --
    # e.g. --policy.reward.distance_scale=0.1; --policy.reward.include_throw=false: no r_t in r_g
    reward: RewardConfig = field(default_factory=RewardConfig)

    # --- learning -------------------------------------------------------------------------
    grasp_learning_online: bool = True  # False: RPGT's grasping, trained from heuristic data only
    are_net_path: str | None = None  # an ARE-Net checkpoint (trained first when missing)
    are_backbone: str = "resnet18"  # the ARE-Net inside this policy (copied from its checkpoint)
    are_encoder_resolution: int = 112  # = AreNetConfig's default (the checkpoint's must match)
    min_grasp_height: float = 0.003  # m: the grasp agent only picks pixels above the bin floor
    no_repeat: bool = True  # never retry a grasp that just failed in an unchanged scene
    # what "the same grasp" is to no_repeat: within this distance [m] of a failed grasp's pixel,
    # and this many rotation steps either way of its rotation
    no_repeat_radius: float = 0.005
    no_repeat_rotations: int = 1
    # The grasps the agent ranks: clear (rotations whose open fingers reach down clear of
    # neighbours and walls, a collision check on the heightmap) or all (every content pixel)
    grasp_candidates: str = "clear"
    grasp_smoothing_px: float = 2.0  # sigma of the Gaussian Q_g is smoothed with before the argmax
    # fcn G-Net: the best `grasp_rerank` local peaks of Q_g (at least `grasp_rerank_px` apart in
    # a rotation's map) are scored again by the mean of their Q and the Q of their mirror image
    # (the patch flipped across the closing axis, a view G-Net trains on); 0: the plain argmax
    grasp_rerank: int = 4
    grasp_rerank_px: int = 6
    grasp_rerank_views: int = 2  # RERANK_VIEWS: 2 (Q and the mirror's) or 4 (+ both half-turned)
    optimizer_lr: float = 1e-3
    lr_decay: float = 0.9995  # per update
    grad_clip_norm: float = 1.0
    device: str | None = "cpu"  # cuda on a GPU machine
    # The networks' arithmetic: auto = bfloat16 where the device has it natively (AMX-BF16 CPUs,
    # CUDA), else float32; fp32 | bf16 to force one (cgtl_lr/utils/precision.py)
    precision: str = "auto"

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {"VISUAL": NormalizationMode.IDENTITY,
                                 "STATE": NormalizationMode.IDENTITY})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.reference not in REFERENCES:
            raise ValueError(f"reference: expected one of {list(REFERENCES)}, got {self.reference!r}")
        if self.reference == "none" and not self.compensation:
            raise ValueError("compensation: a method without a throw reference needs MTC-Net "
                             "(compensation: true) to choose the speed")
        if self.aim_height not in AIM_HEIGHTS:
            raise ValueError(f"aim_height: expected one of {list(AIM_HEIGHTS)}, got {self.aim_height!r}")
        if not (isinstance(self.aim_beyond, (int, float)) and abs(self.aim_beyond) <= MAX_AIM_BEYOND):
            raise ValueError(f"aim_beyond: expected metres in [-{MAX_AIM_BEYOND:g}, {MAX_AIM_BEYOND:g}] "
                             f"(within half a compartment), got {self.aim_beyond!r}")
        if self.grasp_candidates not in ("clear", "all"):
            raise ValueError(f"grasp_candidates: expected 'clear' or 'all', got {self.grasp_candidates!r}")
        if self.reward.counterfactual_height not in COUNTERFACTUAL_HEIGHTS:
            raise ValueError(f"reward.counterfactual_height: expected one of {list(COUNTERFACTUAL_HEIGHTS)}, "
                             f"got {self.reward.counterfactual_height!r}")
        if self.grasp_rerank_views not in RERANK_VIEWS:
            raise ValueError(f"grasp_rerank_views: expected one of {list(RERANK_VIEWS)}, got {self.grasp_rerank_views!r}")
        check_precision(self.precision, "precision")
        if self.compensation_bins < 2:
            raise ValueError(f"compensation_bins: expected >= 2, got {self.compensation_bins}")
        if not self.input_features:
            size = self.image_size
            self.input_features = {
                S.COLOR: PolicyFeature(type=FeatureType.VISUAL, shape=(3, size, size)),
                S.DEPTH: PolicyFeature(type=FeatureType.VISUAL, shape=(1, size, size)),
                S.TARGET: PolicyFeature(type=FeatureType.STATE, shape=(3,)),
                S.MASS: PolicyFeature(type=FeatureType.STATE, shape=(1,)),
            }
        if not self.output_features:
            self.output_features = {S.ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(4,))}

    def uses_drag_shortcut(self) -> bool:
        """Whether MTC-Net has the drag shortcut: it needs the mass and LTR's k."""
        return self.compensation and self.mtc_drag_shortcut and self.mtc_uses_mass and self.reference == "ltr"

    def grasp_q_max(self) -> float:
        """The largest reward a grasp can earn (r_0, plus w when r_g holds r_t): Q_g's scale."""
        r = self.reward
        return r.grasp_reward + (r.throw_weight if r.include_throw else 0.0)

    # Compensation values v_c (or absolute speeds without a reference) of Q_t's channels.
    def compensation_values(self) -> list[float]:
        n = self.compensation_bins
        if self.reference == "none":
            lo, hi = self.speed_range
        else:
            lo, hi = -self.compensation_range, self.compensation_range
        return [lo + (hi - lo) * i / (n - 1) for i in range(n)]


    def validate_features(self) -> None:
        for key in (S.COLOR, S.DEPTH, S.TARGET):
            if key not in self.input_features:
                raise ValueError(f"{self.type} input_features: expected {key}")


@dataclass
class GraspOnlyRewardConfig(RewardConfig):
    """The rewards of the methods whose r_g is r_0 alone: the throw's performance is not in it.

    Its own class, not RewardConfig(include_throw=False) from a default factory: draccus builds
    a partly overridden nested config (`--policy.reward.distance_scale=0.1`) from its class's
    defaults, so a factory's values would be lost."""

    include_throw: bool = False


# Table I-III baselines and variants (paper IV-B), then the Table IV ablations (which of v_r,
# the mass and Q_g MTC-Net gets). Each only changes defaults of CGTLConfig.
@PreTrainedConfig.register_subclass("cgtl_i")
@dataclass
class CGTLIConfig(CGTLConfig):
    """CGTL-I: MTC-Net with its own image and position encoders."""

    shared_encoders: bool = False


@PreTrainedConfig.register_subclass("cgtl_minus")
@dataclass
class CGTLMinusConfig(CGTLConfig):
    """CGTL-minus: no throw performance in the grasp reward, no Q_g into MTC-Net."""

    reward: GraspOnlyRewardConfig = field(default_factory=GraspOnlyRewardConfig)
    mtc_uses_grasp_affordance: bool = False


@PreTrainedConfig.register_subclass("g_ltr")
@dataclass
class GLTRConfig(CGTLConfig):
    """G-LTR: G-Net and the learning-based throw reference, no compensation."""

    reward: GraspOnlyRewardConfig = field(default_factory=GraspOnlyRewardConfig)
    compensation: bool = False


@PreTrainedConfig.register_subclass("g_ipe")
@dataclass
class GIPEConfig(CGTLConfig):
    """G-IPE: G-Net and the ideal projectile."""

    reward: GraspOnlyRewardConfig = field(default_factory=GraspOnlyRewardConfig)
    compensation: bool = False
    reference: str = "ipe"


@PreTrainedConfig.register_subclass("rpgt")
@dataclass
class RPGTConfig(CGTLConfig):
    """RPGT (TossingBot-style residual physics): the ideal projectile plus a residual from
    visual features only; grasping trained from the heuristic's recordings, not online."""

    reference: str = "ipe"
    compensation_range: float = 0.5  # the ideal projectile is a median 0.18 m/s too slow: wide bins
    reward: GraspOnlyRewardConfig = field(default_factory=GraspOnlyRewardConfig)
    mtc_uses_mass: bool = False
    mtc_uses_grasp_affordance: bool = False
    mtc_uses_are_features: bool = False
    grasp_learning_online: bool = False


@PreTrainedConfig.register_subclass("cgtl_1")
@dataclass
class CGTL1Config(CGTLConfig):
    """CGTL(1): no throw reference (MTC-Net scores absolute speeds), no mass, no Q_g."""

    reference: str = "none"
    mtc_uses_mass: bool = False
    mtc_uses_grasp_affordance: bool = False


@PreTrainedConfig.register_subclass("cgtl_2")
@dataclass
class CGTL2Config(CGTLConfig):
    """CGTL(2): the throw reference v_r only."""

    mtc_uses_mass: bool = False
    mtc_uses_grasp_affordance: bool = False


@PreTrainedConfig.register_subclass("cgtl_3")
@dataclass
class CGTL3Config(CGTLConfig):
    """CGTL(3): v_r and the mass."""

    mtc_uses_grasp_affordance: bool = False


@PreTrainedConfig.register_subclass("cgtl_4")
@dataclass
class CGTL4Config(CGTLConfig):
    """CGTL(4): v_r and the grasp affordance."""

    mtc_uses_mass: bool = False


METHOD_CONFIGS = {
    "rpgt": RPGTConfig, "g_ipe": GIPEConfig, "g_ltr": GLTRConfig, "cgtl_minus": CGTLMinusConfig,
    "cgtl_i": CGTLIConfig, "cgtl": CGTLConfig, "cgtl_1": CGTL1Config, "cgtl_2": CGTL2Config,
    "cgtl_3": CGTL3Config, "cgtl_4": CGTL4Config,
}
