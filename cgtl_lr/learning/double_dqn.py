"""Double DQN for CGTL's two agents (paper III-C, Eqs. 10-13), read top to bottom.

Grasp agent:  Q_g(s, a) with a = (pixel, rotation) over G-Net's 18 x 224 x 224 output.
    y_g = r_g + gamma_g (1 - done) Q_g_target(s', argmax_a' Q_g_online(s', a'))
Throw agent:  Q_t(s, a) with a = one of K compensation velocities, read at the grasp pixel.
    y_t = r_t (+ gamma_t (1 - done) ... as above; gamma_t = 0: each throw is one decision)
    With gamma_t = 0 a recorded throw also carries the reward r_j every compensation j would
    have earned (PE-AD with the throw's k-bar: cgtl_lr/learning/counterfactual.py), and all K
    channels at the grasp pixel regress onto their r_j; the conservative term is then needed
    only for throws without (one known channel).
The online network picks the next action, the target network values it (van Hasselt et al.);
targets are copied from the online networks every `target_update_period` updates. The loss is
the MSE of Eq. 13 or a Huber loss; Adam at 1e-3 with exponential decay and clipping (III-D).

A conservative term (`cql_alpha`, 0.5 by default; 0 gives the paper's plain Double DQN):
    loss += cql_alpha * (logsumexp_a Q(s, a) - Q(s, a_data))      (CQL(H), Kumar et al. 2020)
over the allowed grasps (18 rotations x the bin's object pixels) or the K compensations at the
grasp pixel. Only the executed action of a recorded attempt gets a TD target; the argmax over
~10^5 others then picks whichever the network happens to overrate. The term pushes those down,
so a greedy policy trained on a few hundred recorded attempts stays near what was tried and
worked, and online exploration corrects the rest.

lerobot's RL building blocks: the config is a registered `RLAlgorithmConfig`, the algorithm an
`RLAlgorithm`, and batches arrive in lerobot's `BatchTransition` layout (our compact replay
buffers, mixed by lerobot's `OnlineOfflineMixer`).
"""

from __future__ import annotations

import contextlib
import copy
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from lerobot.rl.algorithms.base import RLAlgorithm
from lerobot.rl.algorithms.configs import RLAlgorithmConfig, TrainingStats

from cgtl_lr.datasets import schema as S
from cgtl_lr.learning.distributed import AgentLosses, Processes
from cgtl_lr.learning.replay import ARE_FEATURES, GRASP_WINDOWS, OBJECT_K, q_at


# States whose whole G-Net maps a throw step computes in one pass on a CPU: 8 at once took
# 454 ms, 2 at a time 302 ms (one thread, bfloat16; the activations of 2 x 18 views stay in cache).
CPU_GRASP_MAPS_PER_PASS = 2


@RLAlgorithmConfig.register_subclass("double_dqn")
@dataclass
class DoubleDQNConfig(RLAlgorithmConfig):
    # The grasp agent scores one-step outcomes by default (gamma 0, measured: policies/README.md;
    # the paper bootstraps over the bin session with 1).
    gamma_grasp: float = 0.0
    gamma_throw: float = 0.0
    # With gamma_throw 0, every recorded throw supervises all compensations with the reward each
    # would have earned (counterfactual targets); false: only the executed one (Double DQN's TD).
    counterfactual_throws: bool = True
    loss: str = "huber"  # "huber" or "mse" (Eq. 13)
    # The grasp agent's loss: auto = bce for a G-Net with logits (fcn), else `loss`
    grasp_loss: str = "auto"
    huber_delta: float = 1.0
    target_update_period: int = 50  # updates between target-network copies
    batch_size: int = 8  # throw transitions an update
    grasp_batch_size: int = 64  # grasp transitions an update (patches for the fcn G-Net)
    # Augmenting each grasp patch (fcn): half turns, mirror images, rotation jitter, 1 px shifts
    grasp_augment: bool = True
    grasp_jitter_deg: float = 5.0
    # Adam's learning rate, its decay and the gradient clipping are the policy's presets
    # (policy.optimizer_lr, policy.lr_decay, policy.grad_clip_norm), as in lerobot.
    # epsilon-greedy exploration while acting online: linear from start to end over decay_steps
    epsilon_start: float = 0.3
    epsilon_end: float = 0.05
    epsilon_decay_attempts: int = 200
    cql_alpha: float = 0.0  # weight of the conservative term (0: the paper's Double DQN)

    @classmethod
    def from_policy_config(cls, policy_cfg) -> "DoubleDQNConfig":
        """lerobot's hook: the defaults (the optimizer presets stay on the policy config)."""
        return cls()

    def epsilon(self, attempt: int) -> float:
        frac = min(1.0, attempt / max(1, self.epsilon_decay_attempts))
        return self.epsilon_start + frac * (self.epsilon_end - self.epsilon_start)


def double_dqn_target(reward: torch.Tensor, done: torch.Tensor, gamma: float,
                      q_online_next: torch.Tensor, q_target_next: torch.Tensor) -> torch.Tensor:
    """y = r + gamma (1 - done) Q_target(s', argmax_a Q_online(s', a)).

    q_online_next, q_target_next: (B, A) action values of the next states (invalid actions
    already at -inf in q_online_next, so the argmax never picks them).
    """
    best = q_online_next.argmax(dim=1, keepdim=True)
    bootstrap = q_target_next.gather(1, best).squeeze(1)
    bootstrap = torch.where(done > 0, torch.zeros_like(bootstrap), bootstrap)  # no inf * 0
    return reward + gamma * bootstrap


def td_loss(prediction: torch.Tensor, target: torch.Tensor, cfg: DoubleDQNConfig) -> torch.Tensor:
    if cfg.loss == "mse":
        return F.mse_loss(prediction, target)
    if cfg.loss == "huber":
        return F.huber_loss(prediction, target, delta=cfg.huber_delta)
    raise ValueError(f"algorithm.loss: expected 'huber' or 'mse', got {cfg.loss!r}")


@contextlib.contextmanager
def evaluating(module: torch.nn.Module):
    """`module` in eval mode inside the block, back in the mode it was in after it."""
    was_training = module.training
    module.eval()
    try:
        yield module
    finally:
        module.train(was_training)


def conservative_gap(q_all: torch.Tensor, q_sa: torch.Tensor) -> torch.Tensor:
    """mean over the batch of logsumexp_a Q(s, a) - Q(s, a_data); q_all (B, A), -inf where not allowed."""
    return (torch.logsumexp(q_all, dim=1) - q_sa).mean()


class DoubleDQN(RLAlgorithm):
    """Owns the target networks and the optimizers; the policy owns the online networks."""

    config_class = DoubleDQNConfig
    name = "double_dqn"

    def __init__(self, policy, config: DoubleDQNConfig, processes: Processes | None = None):
        self.policy = policy
        self.config = config
        # The CPU G-Net learns from patches around the executed grasps (far cheaper than maps)
        # and gives logits: BCE on the success probability, unless the config asks otherwise.
        self.patch_learning = hasattr(policy.gnet, "patch_logits")
        kind = config.grasp_loss if config.grasp_loss != "auto" else ("bce" if self.patch_learning else config.loss)
        if kind not in ("bce", "huber", "mse"):
            raise ValueError(f"algorithm.grasp_loss: expected auto, bce, huber or mse, got {config.grasp_loss!r}")
        if kind == "bce" and config.gamma_grasp > 0:
            raise ValueError("algorithm.grasp_loss: bce scores one-step grasp outcomes (Q in [0, r_max]); "
                             "with algorithm.gamma_grasp > 0 use huber or mse")
        if kind == "bce" and not self.patch_learning:
            raise ValueError(f"algorithm.grasp_loss: bce needs a G-Net with logits (policy.backbone=fcn); "
                             f"{policy.config.backbone} learns with huber or mse")
        self.grasp_loss_kind = kind
        self.target_gnet = copy.deepcopy(policy.gnet).requires_grad_(False)
        self.target_mtc = copy.deepcopy(policy.mtc).requires_grad_(False) if policy.mtc is not None else None
        self.optimizers = self.make_optimizers_and_scheduler()
        self.updates = 0
        # The losses' gradient-carrying passes, in DDP under `accelerate launch` (distributed.py)
        self.processes = processes or Processes()
        self.agent_losses = self.processes.prepare(AgentLosses(self))

    def make_optimizers_and_scheduler(self) -> dict:
        p = self.policy.config
        opts = {"grasp": torch.optim.Adam(self.policy.gnet.parameters(), lr=p.optimizer_lr)}
        if self.policy.mtc is not None:
            opts["throw"] = torch.optim.Adam(self.policy.mtc.parameters(), lr=p.optimizer_lr)
        self.schedulers = {k: torch.optim.lr_scheduler.ExponentialLR(o, gamma=p.lr_decay)
                           for k, o in opts.items()}
        return opts

    def bootstraps(self, agent: str) -> bool:
        """Whether the `agent`'s ("grasp" or "throw") targets read next states (gamma > 0)."""
        return (self.config.gamma_grasp if agent == "grasp" else self.config.gamma_throw) > 0

    def state_keys(self, agent: str) -> frozenset:
        """The observation tensors the `agent`'s losses read: a G-Net that learns from depth
        patches (the fcn, without colour) reads neither colour nor the object mask."""
        keys = {S.DEPTH, S.TARGET, S.MASS}
        if agent == "throw" or not self.patch_learning or getattr(self.policy.gnet, "use_color", True):
            keys.add(S.COLOR)
        if agent == "throw" and self.policy.mtc is not None and self.policy.config.mtc_uses_are_features:
            keys.add(ARE_FEATURES)  # (where the replay holds them: AgentBuffers.fill_features)
        return frozenset(keys)

    def are_features(self, color: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """ARE-Net's k_u as a throw update reads them, for the replay to store once a state."""
        p = self.policy
        with torch.no_grad(), p.autocast():
            return p.are_net.image_features(color, depth).float()

    def get_optimizers(self) -> dict:
        return self.optimizers

    # ---------------------------------------------------------------- the grasp agent
    def grasp_loss(self, batch: dict) -> tuple[torch.Tensor, dict]:
        s, a = batch["state"], batch["action"]
        policy, cfg = self.policy, self.config
        gnet = policy.gnet
        with torch.no_grad():
            y = batch["reward"]
            if cfg.gamma_grasp > 0:  # bootstrap from the session's next state
                s_next = batch["next_state"]
                valid = policy.grasp_mask(s_next[S.DEPTH]).expand(-1, policy.config.rotations, -1, -1)
                q_online_next, _, _ = gnet(s_next.get(S.COLOR), s_next[S.DEPTH], s_next[S.TARGET][:, :2])
                q_target_next, _, _ = self.target_gnet(s_next.get(S.COLOR), s_next[S.DEPTH], s_next[S.TARGET][:, :2])
                q_online_next = q_online_next.masked_fill(~valid, float("-inf")).flatten(1)
                y = double_dqn_target(y, batch["done"], cfg.gamma_grasp, q_online_next, q_target_next.flatten(1))
        q_all = None
        if cfg.cql_alpha > 0 or not self.patch_learning:  # the whole map: 18 x H x W actions
            q_all, _, _ = gnet(s.get(S.COLOR), s[S.DEPTH], s[S.TARGET][:, :2])
            q_sa = q_at(q_all, a)
        if self.grasp_loss_kind == "bce":
            # Q = q_max sigmoid(logit): a success probability scaled to the largest reward
            logit = self.grasp_logits(s, a) if q_all is None else torch.logit(
                (q_sa / gnet.q_max).clamp(1e-6, 1 - 1e-6))
            q_sa = gnet.q_max * torch.sigmoid(logit)
            loss = F.binary_cross_entropy_with_logits(logit, (y / gnet.q_max).clamp(0.0, 1.0))
        else:
            if q_all is None:
                q_sa = gnet.q_max * torch.sigmoid(self.grasp_logits(s, a))
            loss = td_loss(q_sa, y, cfg)
        info = {"grasp_loss": loss.item(), "grasp_q": q_sa.detach().mean().item(), "grasp_y": y.mean().item()}
        if cfg.cql_alpha > 0:
            allowed = policy.grasp_mask(s[S.DEPTH]).expand(-1, q_all.shape[1], -1, -1)
            gap = conservative_gap(q_all.masked_fill(~allowed, float("-inf")).flatten(1), q_sa)
            loss = loss + cfg.cql_alpha * gap
            info["grasp_cql_gap"] = gap.item()
        return loss, info

    def grasp_logits(self, s: dict, a: torch.Tensor) -> torch.Tensor:
        """Logits of the executed grasps from the patches G-Net sees of them, augmented in
        training: a half turn (the same grasp for a two-finger gripper), a mirror image across
        the closing axis, +-grasp_jitter_deg of rotation and +-1 pixel of shift."""
        gnet, cfg = self.policy.gnet, self.config
        pixel = a[:, :2].float()
        angle = a[:, 2].float() * (math.pi / self.policy.config.rotations)
        mirror = None
        if cfg.grasp_augment and self.policy.training:
            n = len(a)
            angle = (angle + math.pi * torch.randint(0, 2, (n,), device=a.device)
                     + math.radians(cfg.grasp_jitter_deg) * (2 * torch.rand(n, device=a.device) - 1))
            pixel = pixel + (2 * torch.rand(n, 2, device=a.device) - 1)
            mirror = torch.rand(n, device=a.device) < 0.5
        return gnet.patch_logits(s.get(S.COLOR), s[S.DEPTH], s[S.TARGET][:, :2], pixel, angle, mirror)

    # ---------------------------------------------------------------- the throw agent
    def throw_q(self, mtc, state: dict, pixels: torch.Tensor | None = None,
                object_k: torch.Tensor | None = None, windows: dict | None = None) -> torch.Tensor:
        """Q_t maps (B, K, H, W), or (B, K) at `pixels` (B, 2) = (u, v) (what a step needs, at a
        fraction of the maps' cost); G-Net (and ARE-Net) features are inputs, without gradient (frozen), and
        computed as at a decision: G-Net in eval mode, so that its batch norm neither uses nor
        updates statistics of the throw batch's whole maps (it learns from grasp patches; the
        running statistics mixed with whole maps cost the grasp agent its skill online).
        `object_k` (B,): LTR's k of each throw's object, for MTC-Net's drag shortcut. `windows`:
        G-Net's outputs at `pixels`, computed before (`grasp_windows`: G-Net is not learning)."""
        p = self.policy
        color, depth, target = state[S.COLOR], state[S.DEPTH], state[S.TARGET][:, :2]
        q_g = g_u = g_p = None
        with torch.no_grad():
            if windows is None and pixels is not None and hasattr(p.gnet, "window_maps"):
                windows = self.grasp_windows(state, pixels)  # G-Net's outputs where Q_t at the pixels reads them
            if windows is None:
                q_g, g_u, g_p = self.grasp_outputs(state)
            k_u = None
            if p.config.mtc_uses_are_features:  # stored with the replay (frozen), else computed
                k_u = state[ARE_FEATURES] if ARE_FEATURES in state else p.are_net.image_features(color, depth)
        if object_k is None and mtc.drag_head is not None:  # not known: the shortcut adds nothing
            object_k = torch.full((len(color),), float("nan"), device=color.device)
        return mtc(color=color, depth=depth, target_xy=target, mass=state[S.MASS],
                   g_u=g_u, g_p=g_p, q_g=q_g, k_u=k_u, at=pixels, object_k=object_k, windows=windows)

    def grasp_outputs(self, state: dict) -> tuple:
        """G-Net's (Q_g, G_u, G_p) of a batch of states, as MTC-Net reads them (no gradient,
        G-Net in eval mode)."""
        p = self.policy
        color, depth, target = state[S.COLOR], state[S.DEPTH], state[S.TARGET][:, :2]
        with torch.no_grad(), evaluating(p.gnet):
            # on a CPU a few states a pass (each is 18 rotated views): 1.5x faster than the batch
            chunk = CPU_GRASP_MAPS_PER_PASS if color.device.type == "cpu" else len(color)
            passes = [p.gnet(color[i:i + chunk], depth[i:i + chunk], target[i:i + chunk])
                      for i in range(0, len(color), chunk)]
            return tuple(None if parts[0] is None else torch.cat(parts) for parts in zip(*passes))

    def grasp_windows(self, state: dict, pixels: torch.Tensor) -> dict | None:
        """G-Net's outputs cut to what MTC-Net's Q_t at `pixels` reads (`MTCNet.grasp_windows`),
        without gradient, G-Net in eval mode (as `grasp_outputs`); None where they cannot be cut.
        The rotated G-Net turns its views back only at the windows (`window_maps`)."""
        p = self.policy
        mtc, gnet = p.mtc, p.gnet
        if mtc is None:
            return None
        grid = (p.config.grasp_resolution + 3) // 4 if hasattr(gnet, "window_maps") else None  # (two stride-2 layers)
        window = mtc.fusion_windows(pixels, grid) if grid is not None else None
        if window is None:
            q_g, g_u, g_p = self.grasp_outputs(state)
            return mtc.grasp_windows(g_u, g_p, q_g, pixels)
        color, depth, target = state[S.COLOR], state[S.DEPTH], state[S.TARGET][:, :2]
        scale = p.config.image_size // grid  # map pixels a cell
        size = (2 * mtc.FUSION_REACH + 1) * scale
        with torch.no_grad(), evaluating(gnet):
            chunk = CPU_GRASP_MAPS_PER_PASS if color.device.type == "cpu" else len(color)
            passes = [gnet.window_maps(color[i:i + chunk], depth[i:i + chunk], target[i:i + chunk],
                                       window[i:i + chunk] * scale, size) for i in range(0, len(color), chunk)]
            q_g, g_u = (torch.cat(parts) for parts in zip(*passes))
        return mtc.grasp_windows(g_u, None, q_g, pixels, window=window)

    def throw_loss(self, batch: dict) -> tuple[torch.Tensor, dict]:
        a = batch["action"]
        object_k = (batch.get("complementary_info") or {}).get(OBJECT_K)
        windows = (batch.get("complementary_info") or {}).get(GRASP_WINDOWS)
        q_all = self.throw_q(self.policy.mtc, batch["state"], a[:, :2], object_k, windows)  # (B, K) at the grasp pixels
        q_sa = q_all.gather(1, a[:, 2:3]).squeeze(1)
        with torch.no_grad():
            y = batch["reward"].clone()
            if self.config.gamma_throw > 0:  # a throw agent that looks past its own throw
                s_next = batch["next_state"]
                k = self.policy.config.compensation_bins
                # the next grasp pixel is not known here: value the next state at the same pixel
                online = self.throw_q(self.policy.mtc, s_next, a[:, :2], object_k)
                target = self.throw_q(self.target_mtc, s_next, a[:, :2], object_k)
                y = double_dqn_target(batch["reward"], batch["done"], self.config.gamma_throw,
                                      online.reshape(-1, k), target.reshape(-1, k))
        counterfactual = (batch.get("complementary_info") or {}).get("counterfactual_reward")
        if counterfactual is not None and self.config.gamma_throw == 0:
            # Every compensation has its target where the throw's k-bar gives one: supervise all
            # K channels at the grasp pixel; rows without fall back to the executed channel.
            known = torch.isfinite(counterfactual).all(dim=1)
            y_all = torch.where(known[:, None], counterfactual.nan_to_num(0.0), y[:, None])
            weight = torch.where(known[:, None], torch.ones_like(q_all),
                                 F.one_hot(a[:, 2], q_all.shape[1]).to(q_all.dtype))
            per_channel = (F.mse_loss(q_all, y_all, reduction="none") if self.config.loss == "mse" else
                           F.huber_loss(q_all, y_all, reduction="none", delta=self.config.huber_delta))
            loss = (per_channel * weight).sum() / weight.sum()
            info = {"throw_loss": loss.item(), "throw_q": q_sa.detach().mean().item(),
                    "throw_counterfactual_share": known.float().mean().item()}
            unknown = ~known
            if self.config.cql_alpha > 0 and bool(unknown.any()):  # only where one channel is known
                gap = conservative_gap(q_all[unknown], q_sa[unknown]) * unknown.float().mean()
                loss = loss + self.config.cql_alpha * gap
                info["throw_cql_gap"] = gap.item()
            return loss, info
        loss = td_loss(q_sa, y, self.config)
        info = {"throw_loss": loss.item(), "throw_q": q_sa.detach().mean().item()}
        if self.config.cql_alpha > 0:  # over the K compensations at the grasp pixel
            gap = conservative_gap(q_all, q_sa)
            loss = loss + self.config.cql_alpha * gap
            info["throw_cql_gap"] = gap.item()
        return loss, info

    # ---------------------------------------------------------------- one training step
    def _step(self, name: str, loss: torch.Tensor, params) -> float:
        opt = self.optimizers[name]
        opt.zero_grad()
        self.processes.backward(loss)
        norm = torch.nn.utils.clip_grad_norm_(params, self.policy.config.grad_clip_norm)
        opt.step()
        self.schedulers[name].step()
        return float(norm)

    def update(self, batch_iterator) -> TrainingStats:
        """One step: next(batch_iterator) gives {"grasp": batch or None, "throw": batch or None}."""
        batches = next(batch_iterator)
        stats = TrainingStats()
        if batches.get("grasp") is not None:
            with self.policy.autocast():  # the policy's precision (losses come out in float32)
                loss, info = self.agent_losses("grasp", batches["grasp"])
            stats.grad_norms["grasp"] = self._step("grasp", loss, self.policy.gnet.parameters())
            stats.losses.update({"grasp_loss": info.pop("grasp_loss")})
            stats.extra.update(info)
        if batches.get("throw") is not None and self.policy.mtc is not None:
            with self.policy.autocast():
                loss, info = self.agent_losses("throw", batches["throw"])
            stats.grad_norms["throw"] = self._step("throw", loss, self.policy.mtc.parameters())
            stats.losses.update({"throw_loss": info.pop("throw_loss")})
            stats.extra.update(info)
        self.updates += 1
        self.optimization_step = self.updates
        if self.updates % self.config.target_update_period == 0:
            self.sync_targets()
        return stats

    def sync_targets(self) -> None:
        self.target_gnet.load_state_dict(self.policy.gnet.state_dict())
        if self.target_mtc is not None:
            self.target_mtc.load_state_dict(self.policy.mtc.state_dict())

    # ---------------------------------------------------------------- checkpointing
    def state_dict(self) -> dict[str, torch.Tensor]:
        out = {f"target_gnet.{k}": v for k, v in self.target_gnet.state_dict().items()}
        if self.target_mtc is not None:
            out.update({f"target_mtc.{k}": v for k, v in self.target_mtc.state_dict().items()})
        return out

    def load_state_dict(self, state_dict: dict[str, torch.Tensor], device="cpu") -> None:
        self.target_gnet.load_state_dict({k[len("target_gnet."):]: v for k, v in state_dict.items()
                                          if k.startswith("target_gnet.")})
        if self.target_mtc is not None:
            self.target_mtc.load_state_dict({k[len("target_mtc."):]: v for k, v in state_dict.items()
                                             if k.startswith("target_mtc.")})

    def load_weights(self, weights: dict, device="cpu") -> None:
        self.policy.load_state_dict(weights, strict=False)

    def get_weights(self) -> dict:
        return self.policy.state_dict()

    def training_state(self) -> dict:
        """Everything besides the policy's weights that an exact resume needs."""
        return {"targets": self.state_dict(), "updates": self.updates,
                "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()},
                "schedulers": {k: s.state_dict() for k, s in self.schedulers.items()}}

    def load_training_state(self, state: dict) -> None:
        self.load_state_dict(state["targets"])
        self.updates = state["updates"]
        self.optimization_step = self.updates
        for k, o in self.optimizers.items():
            o.load_state_dict(state["optimizers"][k])
        for k, s in self.schedulers.items():
            s.load_state_dict(state["schedulers"][k])
