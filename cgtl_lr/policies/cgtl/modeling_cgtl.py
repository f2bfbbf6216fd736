"""The CGTL policy family: a grasp agent (G-Net) and a throw agent (a reference plus, maybe,
MTC-Net) in one lerobot PreTrainedPolicy; the networks are in networks.py and grasp_fcn.py.
"""

from __future__ import annotations

import numpy as np
import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor

from cgtl_lr.datasets import schema as S
from cgtl_lr.physics import held_release, release_speed
from cgtl_lr.policies.base import GraspDecision, ThrowDecision
from cgtl_lr.policies.cgtl import configuration_cgtl as C
from cgtl_lr.policies.cgtl.failure_memory import FailureMemory
from cgtl_lr.policies.cgtl.networks import MTCNet, make_grasp_net
from cgtl_lr.policies.grasp_geometry import clear_grasps
from cgtl_lr.policies.image_filters import gaussian_blur2d, max_filter2d
from cgtl_lr.policies.ltr import LearnedThrowReference, lying_centre_height
from cgtl_lr.sim.config import BinConfig, GraspConfig, GripperConfig
from cgtl_lr.utils.precision import autocast, compute_dtype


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
        self.gnet = make_grasp_net(config)
        self.are_net = None
        if config.reference == "ltr" or (config.compensation and config.mtc_uses_are_features):
            from cgtl_lr.policies.are_net import AreNetConfig, AreNetPolicy

            # Filled from are_net_path by the trainer; saved inside this checkpoint.
            self.are_net = AreNetPolicy(AreNetConfig(backbone=config.are_backbone, device=config.device,
                                                     encoder_resolution=config.are_encoder_resolution))
            for p in self.are_net.parameters():
                p.requires_grad_(False)
            dtype = compute_dtype(config.precision, config.device)
            if dtype != torch.float32:
                # Frozen, so its trunks may hold the weights in the format they compute in:
                # autocast would cast the same 22 M weights at every call (8 ms a decision).
                self.are_net.encoder.to(dtype)
            self.ltr = LearnedThrowReference(self.are_net)
        are_channels = self.are_net.encoder.out_channels if self.are_net is not None else 0
        grasp_channels = getattr(self.gnet, "feature_channels", None) or self.gnet.image_encoder.out_channels
        self.mtc = (MTCNet(config, are_channels, grasp_channels, grasp_has_position=config.backbone != "fcn")
                    if config.compensation else None)
        self.register_buffer("compensations", torch.tensor(config.compensation_values()),
                             persistent=False)
        # NHWC convolutions: a decision is 1.4x faster on a 2-core CPU (bench_policy.py) and
        # the weights save and load as usual.
        self.to(memory_format=torch.channels_last)
        self.epsilon = 0.0  # exploration rate of choose_grasp / choose_throw (set by the trainer)
        self.rng = np.random.default_rng(0)
        self._cache: tuple | None = None  # the last observation's network outputs
        px = BinConfig().inner_size / config.image_size  # metres a heightmap pixel
        self.memory = FailureMemory(radius=round(config.no_repeat_radius / px),  # failed grasps (no_repeat)
                                    rotations=config.no_repeat_rotations)

    # ---------------------------------------------------------------- the two Q-networks
    def autocast(self):
        """The networks' arithmetic (`precision`): bfloat16 autocast where native, else none."""
        device = next(self.parameters()).device
        return autocast(compute_dtype(self.config.precision, device), device)

    def grasp_q(self, color: Tensor, depth: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return self.gnet(color, depth, target_xy)

    def throw_q(self, color, depth, target_xy, mass, q_g=None, g_u=None, g_p=None, object_k=None) -> Tensor:
        """Q_t (B, K, H, W); G-Net's outputs are computed (without gradient) when not given;
        `object_k` (B,) or (B, H, W): LTR's k for the drag shortcut (default: the ARC-map's)."""
        if self.mtc is None:
            raise RuntimeError(f"{self.name} has no compensation network")
        if q_g is None or g_u is None:
            with torch.no_grad():
                q_g, g_u, g_p = self.gnet(color, depth, target_xy)
        k_u = None
        if self.config.mtc_uses_are_features:
            with torch.no_grad():
                k_u = self.are_net.image_features(color, depth)
        if object_k is None and self.mtc.drag_head is not None:
            with torch.no_grad():
                object_k = self.are_net.arc_map_from_features(
                    self.are_net.image_features(color, depth), mass, color.shape[-2:])[:, 0]
        with self.autocast():
            return self.mtc(color=color, depth=depth, target_xy=target_xy, mass=mass, g_u=g_u.detach(),
                            g_p=None if g_p is None else g_p.detach(), q_g=q_g.detach(), k_u=k_u,
                            object_k=object_k)

    def grasp_mask(self, depth: Tensor) -> Tensor:
        """Pixels the grasp agent may choose: the bin's contents, not its empty floor."""
        return depth > self.config.min_grasp_height

    @torch.inference_mode()
    def grasp_map(self, observation: dict) -> Tensor:
        """Q_g (R, H, W) of an observation as the agent ranks it (smoothed, not yet masked)."""
        return self.smoothed(self._observe(observation)["q_g"][0])

    def smoothed(self, q_g: Tensor) -> Tensor:
        """Q_g (R, H, W) averaged over `grasp_smoothing_px` (a Gaussian's sigma): the argmax of
        a few hundred thousand noisy estimates picks an outlier; of a smoothed map, a plateau."""
        sigma = self.config.grasp_smoothing_px
        if sigma <= 0:
            return q_g
        return gaussian_blur2d(q_g, sigma)

    def _observe(self, observation: dict, grasp: bool = True) -> dict:
        """Network outputs for one observation, computed once and shared by the grasp and the
        throw decision of an attempt (both see the heightmaps taken before the grasp). G-Net
        (and the candidate grasps) only when asked (`grasp`): the throw reference needs ARE-Net's
        features alone."""
        key = (hash(np.ascontiguousarray(observation["color"]).tobytes()),
               hash(np.ascontiguousarray(observation["depth"], np.float32).tobytes()),
               tuple(np.asarray(observation["target"], float).round(6)))
        if self._cache is None or self._cache[0] != key:
            device = next(self.parameters()).device
            color, depth, target, _ = _to_tensors(observation, device)
            out = {"color": color, "depth": depth, "target": target}
            if self.are_net is not None:
                with self.autocast():  # (kept in float32: every consumer may read it)
                    out["k_u"] = self.are_net.image_features(color, depth).float()
            self._cache = (key, out)
        out = self._cache[1]
        if grasp and "q_g" not in out:
            with self.autocast():
                out["q_g"], out["g_u"], out["g_p"] = self.gnet(out["color"], out["depth"], out["target"])
        return out

    def train(self, mode: bool = True):
        """Also forgets the cached network outputs: after training, decisions compute afresh.
        ARE-Net stays in eval mode: it is frozen here, and its batch norm keeps the statistics
        it was trained with (in train mode every throw batch would move them)."""
        self._cache = None
        super().train(mode)
        if self.are_net is not None:
            self.are_net.eval()
        return self

    # --------------------------------------------------------------- the policy protocol
    def reset(self, seed: int | None = None) -> None:
        """A new bin session: a fresh failure memory (and random stream, given a seed)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.memory.clear()

    def candidate_tiers(self, depth: Tensor) -> list[Tensor]:
        """(R, H, W) grasp sets the agent chooses among, narrowest first: with
        `grasp_candidates: clear`, rotations whose open fingers reach down clear of neighbours
        and walls (policies/grasp_geometry.py); then every pixel of the bin's contents; then
        the whole heightmap. The greedy choice comes from the first set with a grasp that has
        not failed in the scene as it is (an object in a corner may have only a few clear
        grasps, all of which can fail)."""
        allowed = self.grasp_mask(depth)[0, 0]
        tiers = [allowed[None].expand(self.config.rotations, -1, -1)] if bool(allowed.any()) else []
        if self.config.grasp_candidates == "clear" and tiers:
            g, b = GraspConfig(), BinConfig()
            clear = clear_grasps(depth, self.config.rotations, b.inner_size, open_width=GripperConfig().open_width,
                                 grasp_depth=g.depth_below_surface, depth_fraction=g.depth_fraction,
                                 wall_height=self.config.bin_wall_height)[0] & tiers[0]
            if bool(clear.any()):
                tiers.insert(0, clear)
        return tiers + [torch.ones(self.config.rotations, *depth.shape[-2:], dtype=torch.bool, device=depth.device)]

    @torch.inference_mode()
    def choose_grasp(self, observation: dict) -> GraspDecision:
        out = self._observe(observation)
        tiers = self.candidate_tiers(out["depth"])
        depth = np.asarray(observation["depth"], np.float32).reshape(tiers[0].shape[1:])
        blocks = self.memory.forbidden(depth, self.config.rotations) if self.config.no_repeat else []
        if self.rng.random() < self.epsilon:  # explore: a random candidate
            rs, vs, us = torch.nonzero(tiers[0], as_tuple=True)
            i = int(self.rng.integers(len(vs)))
            decision = GraspDecision((int(us[i]), int(vs[i])), int(rs[i]))
        else:
            q_g = self.smoothed(out["q_g"][0])
            # the first set with an untried grasp (all tried everywhere: the plain first set;
            # nothing failed yet: the first set, which always has a grasp)
            allowed = tiers[0]
            if blocks:
                untried = torch.ones_like(tiers[0])
                for rotation, rows, cols in blocks:
                    untried[rotation, rows, cols] = False
                for t in tiers:
                    if bool((candidates := t & untried).any()):
                        allowed = candidates
                        break
            q = torch.where(allowed, q_g, torch.tensor(float("-inf"), dtype=q_g.dtype, device=q_g.device))
            if self.config.grasp_rerank > 0 and hasattr(self.gnet, "patch_logits"):
                decision = self.reranked(out, q)
            else:
                flat = int(torch.argmax(q))
                rotation, rest = divmod(flat, q.shape[1] * q.shape[2])
                v, u = divmod(rest, q.shape[2])
                decision = GraspDecision((u, v), rotation)
        self.memory.tried(decision, depth)
        return decision

    def rerank_candidates(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(rotation, v, u) of the best `grasp_rerank` local peaks of q (R, H, W), best first:
        pixels that are the maximum of their (2 `grasp_rerank_px` + 1)-square in their
        rotation's map (so distinct grasps, not the neighbours of one plateau)."""
        r, h, w = q.shape
        low = torch.tensor(float("-inf"), dtype=q.dtype, device=q.device)
        peaks = torch.where(q == max_filter2d(q, 2 * self.config.grasp_rerank_px + 1), q, low).view(r * h, w)
        # the k best values lie in the k rows with the best maxima: a top-k over those rows,
        # not over all R H W values (2 ms on a CPU)
        k = min(self.config.grasp_rerank, r * h)
        rows = torch.topk(peaks.amax(dim=1), k).indices
        values, top = torch.topk(peaks[rows].flatten(), k)
        keep = torch.isfinite(values)
        keep[0] = True  # (q has a finite value: the candidate set is never empty)
        row, u = rows[top // w][keep], (top % w)[keep]
        return row // h, row % h, u

    def reranked(self, out: dict, q: Tensor) -> GraspDecision:
        """The greedy grasp among `rerank_candidates` by the mean of its (smoothed) Q_g and the
        Q_g of its other views: its mirror image (`grasp_rerank_views: 2`), and with 4 also both
        turned half a turn (the same grasp for a two-finger gripper). These views are what G-Net
        learns from (its patch augmentation); the mean of several views ranks more reliably
        than one view.
        Measured (cgtl_r7, 10 x 50 attempts, seeds 0 and 1, 2 views): GSR 75.6 -> 81.2 % and
        75.2 -> 79.0 % seen, 69.8 -> 76.4 % and 72.2 -> 84.6 % unseen (policies/README.md)."""
        rotation, v, u = self.rerank_candidates(q)
        k = len(rotation)
        angle = rotation.float() * (np.pi / self.config.rotations)
        views = self.config.grasp_rerank_views
        n = views - 1  # patches a candidate: the map gives the first view
        mirror = torch.ones(k * n, dtype=torch.bool, device=q.device)
        angles = angle.repeat(n)
        if views == 4:  # mirror, half turn, half turn mirrored
            mirror[k:2 * k] = False
            angles[k:] = angles[k:] + np.pi
        with self.autocast():
            logits = self.gnet.patch_logits(
                out["color"].expand(k * n, -1, -1, -1), out["depth"].expand(k * n, -1, -1, -1),
                out["target"].expand(k * n, -1), torch.stack([u, v], dim=1).repeat(n, 1), angles, mirror=mirror)
        others = self.gnet.q_max * torch.sigmoid(logits.float()).view(n, k)
        score = (q[rotation, v, u].float() + others.sum(0)) / views
        j = int(torch.argmax(score))
        return GraspDecision((int(u[j]), int(v[j])), int(rotation[j]))

    def reference_speed(self, observation: dict, grasp: GraspDecision, geometry: dict) -> float:
        """v_r of this method: LTR (ARE-Net's k with PE-AD), the ideal projectile (PE-AD at
        k = 0, also LTR's fallback where no drag-consistent speed exists), or none."""
        return self.throw_reference(observation, grasp, geometry)[0]

    def throw_reference(self, observation: dict, grasp: GraspDecision, geometry: dict) -> tuple[float, float]:
        """(v_r, k): the reference speed (`reference_speed`) and LTR's k of the grasped object
        [N s/m] (NaN for the other references)."""
        if self.config.reference == "none":
            return 0.0, float("nan")
        d, h, a, f = geometry["distance"] + self.config.aim_beyond, geometry["height"], geometry["elevation"], 1.0
        if self.config.aim_height == "object_centre" and self.config.reference == "ltr":
            h += lying_centre_height(np.asarray(observation["depth"]), observation.get("grasp_mask"))
        ideal = float(release_speed(d, h, 1.0, 0.0, a))
        if self.config.throw_lever and "lever_offset" in geometry:  # the held object's own release
            lever = held_release(d, h, a, geometry["lever_offset"], geometry["lever_velocity"])
            if np.isfinite(held := float(release_speed(*lever[:2], 1.0, 0.0, lever[2])) / lever[3]):
                (d, h, a, f), ideal = lever, held
        if self.config.reference == "ipe":
            return ideal, float("nan")
        mass = float(np.asarray(observation.get("mass", [0.0])).reshape(-1)[0])
        out = self._observe(observation, grasp=False)
        with self.autocast():
            ref = self.ltr.reference(observation, mass, grasp.pixel, {"distance": d, "height": h, "elevation": a},
                                     observation.get("grasp_mask"), features=out["k_u"])
        return (ref.speed / f if np.isfinite(ref.speed) else ideal), float(ref.k)

    @torch.inference_mode()
    def choose_throw(self, observation: dict, grasp: GraspDecision, geometry: dict) -> ThrowDecision:
        self.memory.held()
        v_r, k = self.throw_reference(observation, grasp, geometry)
        if self.mtc is None:
            return ThrowDecision(speed=v_r, reference_speed=v_r, compensation_speed=0.0)
        index = self.choose_compensation(observation, grasp, k)
        v_c = float(self.compensations[index])
        return ThrowDecision(speed=max(0.05, v_r + v_c), reference_speed=v_r, compensation_speed=v_c)

    def object_k(self, observation: dict, grasp: GraspDecision) -> float:
        """LTR's k of the grasped object [N s/m] (what MTC-Net's drag shortcut reads)."""
        mass = float(np.asarray(observation.get("mass", [0.0])).reshape(-1)[0])
        out = self._observe(observation, grasp=False)
        with self.autocast():
            return self.ltr.object_k(observation, mass, grasp.pixel, observation.get("grasp_mask"), out["k_u"])

    @torch.inference_mode()
    def throw_values(self, observation: dict, grasp: GraspDecision, object_k: float | None = None) -> np.ndarray:
        """Q_t (K,) of every compensation at the grasp pixel, as MTC-Net scores them; `object_k`
        is LTR's k of the grasped object (computed when not given and the network reads it)."""
        out = self._observe(observation)
        mass = torch.as_tensor(np.asarray(observation.get("mass", [0.0]), np.float32).reshape(-1)[:1],
                               device=out["color"].device)
        pixel = torch.tensor([grasp.pixel], device=mass.device)
        k = None
        if self.mtc.drag_head is not None:
            if object_k is None or not np.isfinite(object_k):
                object_k = self.object_k(observation, grasp)
            k = torch.tensor([float(object_k)], device=mass.device)
        with self.autocast():
            q_t = self.mtc(color=out["color"], depth=out["depth"], target_xy=out["target"], mass=mass,
                           g_u=out["g_u"], g_p=out["g_p"], q_g=out["q_g"], k_u=out.get("k_u"), at=pixel,
                           object_k=k)
        return q_t[0].float().cpu().numpy()

    @torch.inference_mode()
    def choose_compensation(self, observation: dict, grasp: GraspDecision, object_k: float | None = None) -> int:
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.config.compensation_bins))
        return int(np.argmax(self.throw_values(observation, grasp, object_k)))

    @torch.inference_mode()
    def maps(self, observation: dict, mass: float) -> dict[str, np.ndarray]:
        """The paper's pictures of one scene (Figs. 7-8), each (H, W): the best grasp Q over
        rotations, the ARC-map (k per pixel, for an object of `mass`) and the throwing
        compensation velocity map (the best-scoring v_c per pixel) where the method has them."""
        out = self._observe(observation)
        maps = {"q_g": out["q_g"][0].amax(dim=0).float().cpu().numpy()}
        m = torch.tensor([float(mass)], device=out["color"].device)
        arc = None
        if self.are_net is not None:
            arc = self.are_net.arc_map_from_features(out["k_u"], m, out["color"].shape[-2:])
            maps["arc_map"] = arc[0, 0].float().cpu().numpy()
        if self.mtc is not None:
            with self.autocast():  # (the drag shortcut reads each pixel's k: its object's, grasped there)
                q_t = self.mtc(color=out["color"], depth=out["depth"], target_xy=out["target"], mass=m,
                               g_u=out["g_u"], g_p=out["g_p"], q_g=out["q_g"], k_u=out.get("k_u"),
                               object_k=None if arc is None else arc[:, 0])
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
