"""ARE-Net (paper Fig. 1): RGB-D heightmaps and the measured mass to an ARC-map of k.

    colour, depth --HeightmapEncoder--> k_u (7 x 7)      mass m --tile--> k_m (7 x 7)
    [k_u, k_m] --fusion (conv, ReLU)--> --decoder (5 transposed convs)--> ARC-map (224 x 224)

Trained with the Smooth-L1 loss of Eq. 8 on the grasped object's pixels only: every other
pixel carries zero loss and so zero gradient. By default (`loss_per_mass`, ours) the error is
measured in k / m, the drag deceleration per unit speed that moves the landing: an error of
0.01 N s/m shifts a 10 g foam ball's throw ten times as far as a 100 g block's, and with the
paper's plain error in k the network fitted the heavy objects' (large, noisy) k and missed
the light ones' (measured: README, ARE-Net). The object's k is the ARC-map averaged over its
mask (or over a patch around the grasp pixel when no mask is known yet).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn

from cgtl_lr.datasets import schema as S
from cgtl_lr.policies.are_net.configuration_are_net import AreNetConfig
from cgtl_lr.policies.backbones import HeightmapEncoder, upsampling_decoder

MASK = S.GRASP_MASK
K_LABEL = "k_label"  # the batch key of the per-attempt k-bar labels (see learning/are_net.py)


def masked_smooth_l1(prediction: Tensor, target: Tensor, mask: Tensor, delta: float,
                     scale: Tensor | None = None) -> Tensor:
    """Eq. 8 averaged over the masked pixels of each sample, then over the batch.

    prediction (B, 1, H, W); target (B,) the k-bar of each attempt; mask (B, 1, H, W) in {0, 1};
    scale (B,): each sample's error is measured in units of its scale (default 1).
    Samples with an empty mask contribute nothing.
    """
    diff = (prediction - target.view(-1, 1, 1, 1)).abs()
    if scale is not None:
        diff = diff / scale.view(-1, 1, 1, 1)
    loss = torch.where(diff < delta, 0.5 * diff**2, delta * (diff - 0.5 * delta))
    pixels = mask.sum(dim=(1, 2, 3))
    per_sample = (loss * mask).sum(dim=(1, 2, 3)) / pixels.clamp(min=1.0)
    has_mask = (pixels > 0).float()
    return (per_sample * has_mask).sum() / has_mask.sum().clamp(min=1.0)


class AreNetPolicy(PreTrainedPolicy):
    """ARE-Net as a lerobot PreTrainedPolicy: its 'action' is the ARC-map."""

    config_class = AreNetConfig
    name = "are_net"

    def __init__(self, config: AreNetConfig, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.encoder = HeightmapEncoder(config.backbone, config.pretrained_backbone_weights,
                                        config.depth_scale, config.encoder_resolution)
        c = config.fusion_channels
        # +1 channel: the tiled mass k_m, so every 7 x 7 block of k_u sees the mass.
        self.fusion = nn.Sequential(
            nn.Conv2d(self.encoder.out_channels + 1, c, kernel_size=1), nn.ReLU(inplace=True),
            nn.Conv2d(c, c, kernel_size=3, padding=1), nn.ReLU(inplace=True))
        self.decoder = upsampling_decoder(c, 1)
        # The mass also reaches the output directly (a learned function of m added to every
        # pixel's logit, zero at the start): a network from random weights otherwise takes
        # thousands of updates to let the tiled mass channel shape the ARC-map.
        self.mass_head = (nn.Sequential(nn.Linear(1, 16), nn.ReLU(inplace=True), nn.Linear(16, 1))
                          if config.mass_shortcut else None)
        if self.mass_head is not None:
            nn.init.zeros_(self.mass_head[-1].weight)
            nn.init.zeros_(self.mass_head[-1].bias)

    # ------------------------------------------------------------------ network
    @torch.no_grad()
    def start_at(self, k: float) -> None:
        """Set the decoder's output bias so that an untrained ARC-map reads about k everywhere."""
        p = min(max(k / self.config.k_max, 1e-3), 1 - 1e-3)
        head = self.decoder[-1]
        head.bias.fill_(float(np.log(p / (1 - p))))

    def image_features(self, color: Tensor, depth: Tensor) -> Tensor:
        """k_u: the shared 7 x 7 image features (MTC-Net reuses them)."""
        return self.encoder(color, depth)

    def arc_map(self, color: Tensor, depth: Tensor, mass: Tensor) -> Tensor:
        """(B, 1, H, W) air-resistance coefficients [N s/m] from colour (B, 3, H, W) in [0, 1],
        depth (B, 1, H, W) in metres and mass (B,) or (B, 1) in kg."""
        return self.arc_map_from_features(self.image_features(color, depth), mass, color.shape[-2:])

    def logits_from_features(self, k_u: Tensor, mass: Tensor) -> Tensor:
        """The ARC-map's logits at the decoder's resolution (float32 under a bfloat16 autocast too)."""
        k_m = (mass.reshape(-1, 1, 1, 1) / self.config.mass_scale).expand(-1, 1, *k_u.shape[-2:])
        logits = self.decoder(self.fusion(torch.cat([k_u, k_m], dim=1))).float()
        if self.mass_head is not None:
            logits = logits + self.mass_head(mass.reshape(-1, 1) / self.config.mass_scale).view(-1, 1, 1, 1)
        return logits

    def arc_map_from_features(self, k_u: Tensor, mass: Tensor, size) -> Tensor:
        """The ARC-map from already computed image features k_u (shared with MTC-Net)."""
        logits = self.logits_from_features(k_u, mass)
        if logits.shape[-2:] != tuple(size):
            logits = F.interpolate(logits, size=tuple(size), mode="bilinear", align_corners=False)
        return self.config.k_max * torch.sigmoid(logits)

    def object_weights(self, shape, mask: Tensor | None = None, pixel: Tensor | None = None) -> Tensor:
        """(B, 1, H, W) weights of the grasped object's pixels: its mask, or a patch around the
        grasp pixel (B, 2) = (u, v) when the mask is empty or not given."""
        b, _, h, w = shape
        weights = torch.zeros(shape, device=self.decoder[-1].weight.device) if mask is None else mask.float()
        empty = weights.sum(dim=(1, 2, 3)) == 0
        if empty.any():
            if pixel is None:
                raise ValueError("object_k: an empty mask needs the grasp pixel")
            r = self.config.grasp_patch_radius
            vv, uu = torch.meshgrid(torch.arange(h, device=weights.device),
                                    torch.arange(w, device=weights.device), indexing="ij")
            u = pixel[:, 0].view(-1, 1, 1)
            v = pixel[:, 1].view(-1, 1, 1)
            patch = (((uu - u) ** 2 + (vv - v) ** 2) <= r * r).float().unsqueeze(1)
            weights = torch.where(empty.view(-1, 1, 1, 1), patch, weights)
        return weights

    def object_k(self, arc_map: Tensor, mask: Tensor | None = None, pixel: Tensor | None = None) -> Tensor:
        """k of the grasped object: the ARC-map's mean over its mask, or over a patch around
        the grasp pixel (B, 2) = (u, v) when the mask is empty or not given."""
        weights = self.object_weights(arc_map.shape, mask, pixel)
        return (arc_map * weights).sum(dim=(1, 2, 3)) / weights.sum(dim=(1, 2, 3)).clamp(min=1.0)

    def object_k_from_features(self, k_u: Tensor, mass: Tensor, size, mask: Tensor | None = None,
                               pixel: Tensor | None = None) -> Tensor:
        """`object_k` of the ARC-map of `arc_map_from_features`, computed at the object's pixels
        only: the decoder's logits bilinearly read there, as the map's upsampling reads them,
        and the decoder itself run only on the box of its output those reads need (a decision
        needs one object's k, not 224 x 224 of them: 1.2 ms against 3.6 for the whole map)."""
        k_m = (mass.reshape(-1, 1, 1, 1) / self.config.mass_scale).expand(-1, 1, *k_u.shape[-2:])
        fused = self.fusion(torch.cat([k_u, k_m.to(k_u.dtype)], dim=1))
        h, w = size
        weights = self.object_weights((len(k_u), 1, h, w), mask, pixel)
        side = fused.shape[-1] * 2 ** sum(isinstance(m, nn.ConvTranspose2d) for m in self.decoder)  # its output
        out = torch.zeros(len(k_u), device=fused.device)
        for i in range(len(k_u)):
            vv, uu = torch.nonzero(weights[i, 0], as_tuple=True)
            # F.interpolate's bilinear (align_corners False) source points, clamped to the map as
            # grid_sample's border padding clamps them (their cells: floor and floor + 1)
            su = ((uu.double() + 0.5) * (side / w) - 0.5).clamp(0, side - 1)
            sv = ((vv.double() + 0.5) * (side / h) - 0.5).clamp(0, side - 1)
            rows = (int(sv.min().floor()), min(side - 1, int(sv.max().floor()) + 1))
            cols = (int(su.min().floor()), min(side - 1, int(su.max().floor()) + 1))
            logits = self.decoder_box(fused[i:i + 1], rows, cols).float()
            if self.mass_head is not None:
                logits = logits + self.mass_head(mass.reshape(-1, 1)[i:i + 1] / self.config.mass_scale).view(1, 1, 1, 1)
            bh, bw = logits.shape[-2:]
            grid = torch.stack([(2 * (su - cols[0]) + 1) / bw - 1, (2 * (sv - rows[0]) + 1) / bh - 1], dim=-1)
            values = F.grid_sample(logits, grid.float().view(1, 1, -1, 2), mode="bilinear", padding_mode="border",
                                   align_corners=False).view(-1)
            k = self.config.k_max * torch.sigmoid(values)
            out[i] = (k * weights[i, 0, vv, uu]).sum() / weights[i, 0, vv, uu].sum().clamp(min=1.0)
        return out

    def decoder_box(self, x: Tensor, rows: tuple[int, int], cols: tuple[int, int]) -> Tensor:
        """The decoder's output (1, 1, ...) on the box rows[0]..rows[1] x cols[0]..cols[1] of its
        whole map, from its input x (1, C, n, n): each transposed convolution (kernel 4, stride 2,
        padding 1: output o reads inputs (o - 2) / 2 .. (o + 1) / 2) computed on the inputs its
        part of the box reads, without padding; the same values as the whole map's there."""
        layers = [m for m in self.decoder if isinstance(m, nn.ConvTranspose2d)]
        boxes = [(rows, cols)]  # the output box of each layer, last first
        for j in reversed(range(len(layers))):
            n_in = x.shape[-1] * 2 ** j  # layer j's input side
            (a, b), (c, d) = boxes[-1]
            boxes.append(((max(0, -(-(a - 2) // 2)), min(n_in - 1, (b + 1) // 2)),
                          (max(0, -(-(c - 2) // 2)), min(n_in - 1, (d + 1) // 2))))
        boxes.reverse()  # boxes[j]: layer j's input box; boxes[j + 1]: its output box
        (r0, r1), (c0, c1) = boxes[0]
        x = x[..., r0:r1 + 1, c0:c1 + 1]
        for j, layer in enumerate(layers):
            (ir, _), (ic, _) = boxes[j]
            (orow, orow1), (ocol, ocol1) = boxes[j + 1]
            y = F.relu(F.conv_transpose2d(x, layer.weight, layer.bias, stride=2, padding=0))
            # without padding, output o_full = 2 i - 1 + k: the crop's first output is 2 i0 - 1
            x = y[..., orow - (2 * ir - 1):orow1 - (2 * ir - 1) + 1, ocol - (2 * ic - 1):ocol1 - (2 * ic - 1) + 1]
        return self.decoder[-1](x)

    # ------------------------------------------------------------------ lerobot API
    def get_optim_params(self) -> dict:
        return self.parameters()

    def reset(self) -> None:
        """ARE-Net keeps no state between calls."""

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Training loss (Eq. 8) of a batch with colour, depth, mass, the grasp mask and k_label."""
        prediction = self.arc_map(batch[S.COLOR], batch[S.DEPTH], batch[S.MASS])
        mask = batch[MASK].float()
        scale = None
        if self.config.loss_per_mass:  # the error in k / m: what moves the landing
            scale = (batch[S.MASS].reshape(-1) / self.config.mass_scale).clamp(min=self.config.loss_min_mass_ratio)
        loss = masked_smooth_l1(prediction, batch[K_LABEL], mask, self.config.smooth_l1_delta, scale)
        with torch.no_grad():
            pixel = batch[S.ACTION][:, :2] if S.ACTION in batch else None
            k = self.object_k(prediction, mask, pixel)
            mse = F.mse_loss(k, batch[K_LABEL])
        return loss, {"loss": float(loss.detach()), "k_mse": float(mse)}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch).unsqueeze(1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The ARC-map (B, 1, H, W) of a batch of observations."""
        return self.arc_map(batch[S.COLOR], batch[S.DEPTH], batch[S.MASS])
