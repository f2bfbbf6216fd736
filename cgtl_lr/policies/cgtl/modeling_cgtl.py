"""G-Net, MTC-Net and the CGTL policy family (paper Figs. 2-4).

G-Net (grasp agent):
    RGB-D --shared image encoder--> G_u (7 x 7)     p = (p_x, p_y) --FC 49--> G_p (7 x 7)
    [G_u, G_p] --fusion convs--> --2 (upsample, conv) [+ depth shortcut] + upsample--> Q_g: 18 rotations x 224 x 224
    g = argmax over rotation and pixel (one forward pass; no rotated copies of the input)

MTC-Net (throw agent), a Q-network over discrete compensation velocities:
    Q_g --grasp-affordance encoder (2 convs)--> G_g;  G_u, G_p (G-Net's, frozen) or its own;
    ARE-Net's image features k_u;  [k_u, G_u, G_p, G_g] --fusion--> l
    [l, p_x, p_y, m tiled] --fusion--> --decoder--> Q_t: K compensations x 224 x 224
    v_c = the best compensation at the grasp pixel;  ||v|| = v_r + v_c  (Eq. 9)
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn

from cgtl_lr.datasets import schema as S
from cgtl_lr.physics import release_speed
from cgtl_lr.policies.base import GraspDecision, ThrowDecision
from cgtl_lr.policies.backbones import RGBDEncoder
from cgtl_lr.policies.cgtl import configuration_cgtl as C
from cgtl_lr.policies.ltr import LearnedThrowReference


class PositionEncoder(nn.Module):
    """p = (p_x, p_y) -> one fully connected layer to h*w values -> a 1 x h x w map G_p."""

    def __init__(self, h: int, w: int):
        super().__init__()
        self.h, self.w = h, w
        self.fc = nn.Linear(2, h * w)

    def forward(self, target_xy: Tensor) -> Tensor:
        return torch.relu(self.fc(target_xy)).view(-1, 1, self.h, self.w)


class AffordanceDecoder(nn.Module):
    """Features -> a per-pixel, per-channel map of `size` x `size` (the Q_g / Q_t decoder).

    Two x2 upsamplings, each followed by a 3 x 3 convolution (paper: G-Net's decoder up-scales
    twice with learned layers, then interpolates to the input size). Bilinear upsampling and a
    convolution rather than stride-2 transposed convolutions: with those, every feature cell
    stamped the same learned kernel onto Q_g, and after a short training Q_g was that lattice,
    the same in every scene.

    `depth_shortcut` (G-Net, `decoder_depth_shortcut`): the depth heightmap, max-pooled to the
    decoder's 4x grid, joins the decoder there, followed by two 5 x 5 convolutions (they see
    +-4 cells, about the open fingers' +-4.7 cm). A randomly initialised stride-32 encoder
    learns where objects are only slowly; this gives the grasp Q local geometry (is there an
    object here, is there room for the fingers at this angle) from the first updates. The
    paper's decoder sees G_u and G_p only; see policies/README.md.

    The 1 x 1 output convolution runs before the final bilinear upsample: both are linear per
    pixel and per channel, so the order changes nothing but the cost."""

    def __init__(self, in_channels: int, out_channels: int, size: int, depth_shortcut: bool = False,
                 depth_scale: float = 0.1):
        super().__init__()
        self.up = nn.Sequential(
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
            nn.Conv2d(in_channels, 64, kernel_size=3, padding=1), nn.ReLU(inplace=True),
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
            nn.Conv2d(64, 32, kernel_size=3, padding=1), nn.ReLU(inplace=True))
        self.depth_shortcut = depth_shortcut
        self.depth_scale = depth_scale
        if depth_shortcut:
            self.local = nn.Sequential(
                nn.Conv2d(32 + 1, 32, kernel_size=5, padding=2), nn.ReLU(inplace=True),
                nn.Conv2d(32, 32, kernel_size=5, padding=2), nn.ReLU(inplace=True))
        self.head = nn.Conv2d(32, out_channels, kernel_size=1)
        self.size = size

    def forward(self, features: Tensor, depth: Tensor | None = None) -> Tensor:
        x = self.up(features)
        if self.depth_shortcut:
            if depth is None:
                raise ValueError("depth: this decoder has a depth shortcut and needs the heightmap")
            d = F.adaptive_max_pool2d(depth / self.depth_scale, x.shape[-2:])
            x = self.local(torch.cat([x, d.to(x.dtype)], dim=1))
        return F.interpolate(self.head(x), size=(self.size, self.size), mode="bilinear", align_corners=False)


class GNet(nn.Module):
    def __init__(self, cfg: C.CGTLConfig):
        super().__init__()
        self.image_encoder = RGBDEncoder(cfg.backbone, cfg.pretrained_backbone_weights,
                                         resolution=cfg.encoder_resolution)
        side = -(-cfg.encoder_resolution // 32)  # the trunk's stride-32 feature map
        self.position_encoder = PositionEncoder(side, side)
        c = cfg.fusion_channels
        self.fusion = nn.Sequential(
            nn.Conv2d(self.image_encoder.out_channels + 1, 2 * c, kernel_size=1), nn.ReLU(inplace=True),
            nn.Conv2d(2 * c, c, kernel_size=3, padding=1), nn.ReLU(inplace=True))
        self.decoder = AffordanceDecoder(c, cfg.rotations, cfg.image_size,
                                         depth_shortcut=cfg.decoder_depth_shortcut)

    def encode(self, color: Tensor, depth: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor]:
        """The shared features G_u and G_p (MTC-Net reuses them)."""
        return self.image_encoder(color, depth), self.position_encoder(target_xy)

    def forward(self, color: Tensor, depth: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        g_u, g_p = self.encode(color, depth, target_xy)
        q_g = self.decoder(self.fusion(torch.cat([g_u, g_p], dim=1)), depth)
        return q_g, g_u, g_p


class MTCNet(nn.Module):
    def __init__(self, cfg: C.CGTLConfig, are_channels: int):
        super().__init__()
        self.cfg = cfg
        side = -(-cfg.encoder_resolution // 32)
        self.side = side
        if not cfg.shared_encoders:  # CGTL-I: its own image and position encoders
            self.image_encoder = RGBDEncoder(cfg.backbone, cfg.pretrained_backbone_weights,
                                             resolution=cfg.encoder_resolution)
            self.position_encoder = PositionEncoder(side, side)
            image_channels = self.image_encoder.out_channels
        else:
            image_channels = 512 if cfg.backbone in ("resnet18", "resnet34") else 2048
        channels = image_channels + 1  # G_u and G_p
        if cfg.mtc_uses_grasp_affordance:
            # Grasp-affordance encoder: two strided convolutions and a ReLU, Q_g -> G_g.
            self.affordance_encoder = nn.Sequential(
                nn.Conv2d(cfg.rotations, 32, kernel_size=8, stride=8), nn.ReLU(inplace=True),
                nn.Conv2d(32, 64, kernel_size=3, padding=1), nn.ReLU(inplace=True))
            channels += 64
        if cfg.mtc_uses_are_features:
            channels += are_channels
        c = cfg.fusion_channels
        self.fusion = nn.Sequential(
            nn.Conv2d(channels, 2 * c, kernel_size=1), nn.ReLU(inplace=True),
            nn.Conv2d(2 * c, c, kernel_size=3, padding=1), nn.ReLU(inplace=True))
        tiled = 2 + (1 if cfg.mtc_uses_mass else 0)  # p_x, p_y and (maybe) m, tiled
        self.fusion2 = nn.Sequential(
            nn.Conv2d(c + tiled, c, kernel_size=3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(c, c, kernel_size=3, padding=1), nn.ReLU(inplace=True))
        self.decoder = AffordanceDecoder(c, cfg.compensation_bins, cfg.image_size)

    def forward(self, *, color: Tensor, depth: Tensor, target_xy: Tensor, mass: Tensor,
                g_u: Tensor | None, g_p: Tensor | None, q_g: Tensor | None,
                k_u: Tensor | None) -> Tensor:
        if not self.cfg.shared_encoders:
            g_u, g_p = self.image_encoder(color, depth), self.position_encoder(target_xy)
        parts = [g_u, g_p]
        if self.cfg.mtc_uses_grasp_affordance:
            g_g = self.affordance_encoder(q_g)
            parts.append(F.adaptive_avg_pool2d(g_g, g_u.shape[-2:]))
        if self.cfg.mtc_uses_are_features:
            parts.append(F.adaptive_avg_pool2d(k_u, g_u.shape[-2:]))
        l_feat = self.fusion(torch.cat(parts, dim=1))
        b, _, h, w = l_feat.shape
        tiles = [target_xy[:, :1], target_xy[:, 1:2]]
        if self.cfg.mtc_uses_mass:
            tiles.append(mass.reshape(-1, 1) / 0.1)
        tiled = torch.cat(tiles, dim=1).view(b, -1, 1, 1).expand(-1, -1, h, w)
        return self.decoder(self.fusion2(torch.cat([l_feat, tiled], dim=1)))


def _to_tensors(observation: dict, device) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    color = torch.from_numpy(np.ascontiguousarray(observation["color"])).to(device)
    depth = np.asarray(observation["depth"], np.float32)
    depth = torch.from_numpy(np.ascontiguousarray(depth.reshape(depth.shape[0], depth.shape[1])))
    target = torch.as_tensor(np.asarray(observation["target"], np.float32)[:2], device=device)
    mass = torch.as_tensor(np.asarray(observation.get("mass", [0.0]), np.float32).reshape(-1)[:1],
                           device=device)
    return (color.permute(2, 0, 1)[None].float() / 255.0, depth.to(device)[None, None],
            target[None], mass)


class CGTLPolicy(PreTrainedPolicy):
    """A grasp agent (G-Net) and a throw agent (a reference plus, maybe, MTC-Net) in one
    lerobot policy. `choose_grasp` / `choose_throw` implement cgtl_lr's GraspThrowPolicy."""

    config_class = C.CGTLConfig
    name = "cgtl"

    def __init__(self, config: C.CGTLConfig, **kwargs):
        super().__init__(config)
        self.config = config
        self.gnet = GNet(config)
        self.are_net = None
        if config.reference == "ltr" or (config.compensation and config.mtc_uses_are_features):
            from cgtl_lr.policies.are_net import AreNetConfig, AreNetPolicy

            # Filled from are_net_path by the trainer; saved inside this checkpoint.
            self.are_net = AreNetPolicy(AreNetConfig(backbone=config.are_backbone, device=config.device,
                                                     encoder_resolution=config.are_encoder_resolution))
            for p in self.are_net.parameters():
                p.requires_grad_(False)
            self.ltr = LearnedThrowReference(self.are_net)
        are_channels = self.are_net.encoder.out_channels if self.are_net is not None else 0
        self.mtc = MTCNet(config, are_channels) if config.compensation else None
        self.register_buffer("compensations", torch.tensor(config.compensation_values()),
                             persistent=False)
        # NHWC convolutions: a decision is 1.4x faster on a 2-core CPU (bench_policy.py) and
        # the weights save and load as usual.
        self.to(memory_format=torch.channels_last)
        self.epsilon = 0.0  # exploration rate of choose_grasp / choose_throw (set by the trainer)
        self.rng = np.random.default_rng(0)
        self._cache: tuple | None = None  # the last observation's network outputs

    # ---------------------------------------------------------------- the two Q-networks
    def grasp_q(self, color: Tensor, depth: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return self.gnet(color, depth, target_xy)

    def throw_q(self, color, depth, target_xy, mass, q_g=None, g_u=None, g_p=None) -> Tensor:
        """Q_t (B, K, H, W); G-Net's outputs are computed (without gradient) when not given."""
        if self.mtc is None:
            raise RuntimeError(f"{self.name} has no compensation network")
        if q_g is None or g_u is None:
            with torch.no_grad():
                q_g, g_u, g_p = self.gnet(color, depth, target_xy)
        k_u = None
        if self.config.mtc_uses_are_features:
            with torch.no_grad():
                k_u = self.are_net.image_features(color, depth)
        return self.mtc(color=color, depth=depth, target_xy=target_xy, mass=mass,
                        g_u=g_u.detach(), g_p=g_p.detach(), q_g=q_g.detach(), k_u=k_u)

    def grasp_mask(self, depth: Tensor) -> Tensor:
        """Pixels the grasp agent may choose: the bin's contents, not its empty floor."""
        return depth > self.config.min_grasp_height

    def _observe(self, observation: dict) -> dict:
        """Network outputs for one observation, computed once and shared by the grasp and the
        throw decision of an attempt (both see the heightmaps taken before the grasp)."""
        key = (hash(np.ascontiguousarray(observation["color"]).tobytes()),
               hash(np.ascontiguousarray(observation["depth"], np.float32).tobytes()),
               tuple(np.asarray(observation["target"], float).round(6)))
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        device = next(self.parameters()).device
        color, depth, target, _ = _to_tensors(observation, device)
        q_g, g_u, g_p = self.gnet(color, depth, target)
        out = {"color": color, "depth": depth, "target": target, "q_g": q_g, "g_u": g_u, "g_p": g_p}
        if self.are_net is not None:
            out["k_u"] = self.are_net.image_features(color, depth)
        self._cache = (key, out)
        return out

    def train(self, mode: bool = True):
        """Also forgets the cached network outputs: after training, decisions compute afresh."""
        self._cache = None
        return super().train(mode)

    # --------------------------------------------------------------- the policy protocol
    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    @torch.inference_mode()
    def choose_grasp(self, observation: dict) -> GraspDecision:
        out = self._observe(observation)
        allowed = self.grasp_mask(out["depth"])[0, 0]
        if not bool(allowed.any()):
            allowed = torch.ones_like(allowed)
        if self.rng.random() < self.epsilon:  # explore: a random rotation on a random object pixel
            vs, us = torch.nonzero(allowed, as_tuple=True)
            i = int(self.rng.integers(len(vs)))
            return GraspDecision((int(us[i]), int(vs[i])), int(self.rng.integers(self.config.rotations)))
        q = out["q_g"][0].masked_fill(~allowed[None], float("-inf"))
        flat = int(torch.argmax(q))
        rotation, rest = divmod(flat, q.shape[1] * q.shape[2])
        v, u = divmod(rest, q.shape[2])
        return GraspDecision((u, v), rotation)

    def reference_speed(self, observation: dict, grasp: GraspDecision, geometry: dict) -> float:
        """v_r of this method: LTR (ARE-Net's k with PE-AD), the ideal projectile (PE-AD at
        k = 0, also LTR's fallback where no drag-consistent speed exists), or none."""
        d, h, a = geometry["distance"], geometry["height"], geometry["elevation"]
        if self.config.reference == "none":
            return 0.0
        ideal = float(release_speed(d, h, 1.0, 0.0, a))
        if self.config.reference == "ipe":
            return ideal
        mass = float(np.asarray(observation.get("mass", [0.0])).reshape(-1)[0])
        out = self._observe(observation)
        ref = self.ltr.reference(observation, mass, grasp.pixel, geometry, observation.get("grasp_mask"),
                                 features=out["k_u"])
        return ref.speed if np.isfinite(ref.speed) else ideal

    @torch.inference_mode()
    def choose_throw(self, observation: dict, grasp: GraspDecision, geometry: dict) -> ThrowDecision:
        v_r = self.reference_speed(observation, grasp, geometry)
        if self.mtc is None:
            return ThrowDecision(speed=v_r, reference_speed=v_r, compensation_speed=0.0)
        index = self.choose_compensation(observation, grasp)
        v_c = float(self.compensations[index])
        return ThrowDecision(speed=max(0.05, v_r + v_c), reference_speed=v_r, compensation_speed=v_c)

    @torch.inference_mode()
    def choose_compensation(self, observation: dict, grasp: GraspDecision) -> int:
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.config.compensation_bins))
        out = self._observe(observation)
        mass = torch.as_tensor(np.asarray(observation.get("mass", [0.0]), np.float32).reshape(-1)[:1],
                               device=out["color"].device)
        q_t = self.mtc(color=out["color"], depth=out["depth"], target_xy=out["target"], mass=mass,
                       g_u=out["g_u"], g_p=out["g_p"], q_g=out["q_g"], k_u=out.get("k_u"))
        u, v = grasp.pixel
        return int(torch.argmax(q_t[0, :, v, u]))

    @torch.inference_mode()
    def maps(self, observation: dict, mass: float) -> dict[str, np.ndarray]:
        """The paper's pictures of one scene (Figs. 7-8), each (H, W): the best grasp Q over
        rotations, the ARC-map (k per pixel, for an object of `mass`) and the throwing
        compensation velocity map (the best-scoring v_c per pixel) where the method has them."""
        out = self._observe(observation)
        maps = {"q_g": out["q_g"][0].amax(dim=0).float().cpu().numpy()}
        m = torch.tensor([float(mass)], device=out["color"].device)
        if self.are_net is not None:
            arc = self.are_net.arc_map_from_features(out["k_u"], m, out["color"].shape[-2:])
            maps["arc_map"] = arc[0, 0].float().cpu().numpy()
        if self.mtc is not None:
            q_t = self.mtc(color=out["color"], depth=out["depth"], target_xy=out["target"], mass=m,
                           g_u=out["g_u"], g_p=out["g_p"], q_g=out["q_g"], k_u=out.get("k_u"))
            maps["compensation"] = self.compensations[q_t[0].argmax(dim=0)].float().cpu().numpy()
        return maps

    # ------------------------------------------------------------------- lerobot API
    def get_optim_params(self) -> dict:
        return [p for p in self.parameters() if p.requires_grad]

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        raise NotImplementedError(
            f"{self.name} learns by Double DQN: see cgtl_lr/learning/double_dqn.py (cgtl-train)")

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """Greedy grasp actions (B, 3) = (u, v, rotation) for a batch of observations; the
        throw follows from `choose_throw`, once the grasp has lifted something."""
        q_g, _, _ = self.gnet(batch[S.COLOR], batch[S.DEPTH], batch[S.TARGET][:, :2])
        q = q_g.masked_fill(~self.grasp_mask(batch[S.DEPTH]), float("-inf"))
        b, r, h, w = q.shape
        flat = torch.argmax(q.view(b, -1), dim=1)
        rotation, rest = flat // (h * w), flat % (h * w)
        return torch.stack([rest % w, rest // w, rotation], dim=1).float()

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch).unsqueeze(1)


# One policy class per method, as lerobot has one per policy type.
class CGTLIPolicy(CGTLPolicy):
    config_class, name = C.CGTLIConfig, "cgtl_i"


class CGTLMinusPolicy(CGTLPolicy):
    config_class, name = C.CGTLMinusConfig, "cgtl_minus"


class GLTRPolicy(CGTLPolicy):
    config_class, name = C.GLTRConfig, "g_ltr"


class GIPEPolicy(CGTLPolicy):
    config_class, name = C.GIPEConfig, "g_ipe"


class RPGTPolicy(CGTLPolicy):
    config_class, name = C.RPGTConfig, "rpgt"


class CGTL1Policy(CGTLPolicy):
    config_class, name = C.CGTL1Config, "cgtl_1"


class CGTL2Policy(CGTLPolicy):
    config_class, name = C.CGTL2Config, "cgtl_2"


class CGTL3Policy(CGTLPolicy):
    config_class, name = C.CGTL3Config, "cgtl_3"


class CGTL4Policy(CGTLPolicy):
    config_class, name = C.CGTL4Config, "cgtl_4"


POLICY_CLASSES = {cls.name: cls for cls in (
    CGTLPolicy, CGTLIPolicy, CGTLMinusPolicy, GLTRPolicy, GIPEPolicy, RPGTPolicy,
    CGTL1Policy, CGTL2Policy, CGTL3Policy, CGTL4Policy)}
