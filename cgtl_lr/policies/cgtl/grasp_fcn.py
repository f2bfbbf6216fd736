"""G-Net as a small fully convolutional network applied to rotated heightmaps.

One network scores grasps for ONE gripper orientation: the heightmap is resampled so the
fingers close along the image's x axis, the network gives a Q value per pixel, and the map is
rotated back. The 18 rotations of Q_g are the same network on 18 rotated copies of the input
(TossingBot / Transporter Nets style), so what it learns about one orientation holds for every
orientation: a rotated scene gives the rotated Q_g (rotation equivariance), and every recorded
grasp teaches all orientations at once.

Geometry (heightmap pixel (u, v) = (column, row), v growing with -y): rotation i closes the
fingers along the world angle phi_i = pi i / R, the image direction (cos phi, -sin phi). The
network works at `resolution` pixels across the bin (112: 2.5 mm a pixel); its receptive field
(75 pixels, 19 cm) covers the open gripper (8.5 cm) and its neighbourhood.

Training needs Q only at the executed grasp: `q_at` resamples a small rotated patch around each
grasp pixel (what the network sees of that grasp at inference) and reads the centre, far
cheaper than the whole map.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_conv_bn_weights

from cgtl_lr.policies.cgtl.configuration_cgtl import CGTLConfig
from cgtl_lr.policies.grasp_geometry import rotated_views, rotation_grids, rotation_thetas, unrotated_maps


# A full-resolution activation of the FCN's passes on a CPU (2-vCPU AMD EPYC, float32, AVX2; the
# same values either way). Width 32: the 18 views of a bin at once (14 MB each at 112 px)
# leave the cache between layers; 6 or 9 at a time took 50-72 ms against 65-95 ms. Width 16
# (7 MB): one pass is the fastest, 31-35 ms against 35-40 with 12 views and 39-45 with 6.
CPU_PASS_BYTES = 7_500_000
# Batch norm with fewer channels than this runs in the contiguous layout on a CPU (ConvBNReLU).
CPU_CHANNELS_LAST_BN = 16


class ConvBNReLU(nn.Sequential):
    """Convolution, batch norm, ReLU. In eval mode the batch norm is folded into the
    convolution's weights (the same values to float rounding, ~20 % faster on a CPU), folded
    again whenever the weights or statistics changed (their version counters), so the folded
    weights never go stale. Where a gradient may be wanted the layers run as they are.

    Given several inputs, the convolution reads their channels one after the other, as it would
    read their concatenation, but as a sum of one convolution each: the same values without the
    concatenated copy (on a CPU a concatenation of NHWC tensors and, in training, the backward
    of the upsampling before it took 2x the time; tests/test_grasp_net.py)."""

    def forward(self, *inputs: Tensor, padding=None) -> Tensor:
        """`padding` overrides the convolution's (0: only the outputs the inputs hold whole)."""
        conv, bn = self[0], self[1]
        if self.training or (torch.is_grad_enabled() and conv.weight.requires_grad):
            weight, bias = conv.weight, conv.bias  # (folded weights would carry no gradient)
        else:
            weight, bias = self.folded()
            bn = None
        out, start = None, 0
        for x in inputs:
            part = F.conv2d(x, weight[:, start:start + x.shape[1]], bias if start == 0 else None, conv.stride,
                            conv.padding if padding is None else padding, conv.dilation)
            out = part if out is None else (out + part if torch.is_grad_enabled() else out.add_(part))
            start += x.shape[1]
        return F.relu(out if bn is None else self.normalised(bn, out), inplace=True)

    @staticmethod
    def normalised(bn: nn.BatchNorm2d, x: Tensor) -> Tensor:
        """bn(x) (training: batch statistics). A CPU's channels-last batch norm is slow for a few
        channels: 64 grasp patches of 4 channels at 79 px took 64 ms forward and backward against
        9.5 ms through the contiguous layout (8 channels: 29 against 18 ms; 16: faster as is)."""
        if (x.device.type == "cpu" and x.shape[1] < CPU_CHANNELS_LAST_BN and x.dim() == 4
                and not x.is_contiguous() and x.is_contiguous(memory_format=torch.channels_last)):
            return bn(x.contiguous()).contiguous(memory_format=torch.channels_last)
        return bn(x)

    def folded(self) -> tuple[Tensor, Tensor]:
        """The convolution's weight and bias with the batch norm folded in (cached), in the
        dtype an active autocast computes in (cast once, not at every call)."""
        conv, bn = self[0], self[1]
        dtype = (torch.get_autocast_dtype(conv.weight.device.type)
                 if torch.is_autocast_enabled(conv.weight.device.type) else conv.weight.dtype)
        key = (dtype,) + tuple((t.data_ptr(), t._version, t.dtype, t.device) for t in
                               (conv.weight, bn.running_mean, bn.running_var, bn.weight, bn.bias))
        cached = self.__dict__.get("_folded")
        if cached is None or cached[0] != key:
            with torch.inference_mode(False), torch.no_grad():  # (plain tensors, usable in any mode)
                weight, bias = fuse_conv_bn_weights(conv.weight, conv.bias, bn.running_mean, bn.running_var,
                                                    bn.eps, bn.weight, bn.bias)
                cached = (key, weight.detach().to(dtype), bias.detach().to(dtype))
            self.__dict__["_folded"] = cached
        return cached[1], cached[2]


def conv(cin: int, cout: int, stride: int = 1, dilation: int = 1, kernel: int = 3) -> ConvBNReLU:
    # Batch norm, not group norm: at inference it is a per-channel affine map, so every output
    # pixel depends on its receptive field alone, on a patch as on the whole view.
    padding = dilation * (kernel // 2)
    return ConvBNReLU(nn.Conv2d(cin, cout, kernel, stride=stride, padding=padding, dilation=dilation, bias=False),
                      nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class OrientedGraspFCN(nn.Module):
    """Per-pixel grasp logits for fingers closing along the image x axis.

    in: (B, C, S, S) rotated heightmap channels and (B, 2) target; out: (B, 1, S, S) logits
    and the bottleneck features (B, F, S/4, S/4). Most of it computes at half and quarter
    resolution so that a CPU trains and decides in time; dilated convolutions at quarter
    resolution give the receptive field (75 pixels), a thin full-resolution stem and head
    keep the millimetres (where a finger lands beside an edge).
    """

    def __init__(self, in_channels: int, width: int = CGTLConfig.grasp_width, target_channels: int = 2):
        super().__init__()
        w = width
        self.stem = conv(in_channels, w // 2)
        self.halfres = nn.Sequential(conv(w // 2, w // 2, stride=2), conv(w // 2, w))
        self.quarterres = nn.Sequential(conv(w, w, stride=2), conv(w, w), conv(w, w, dilation=2),
                                        conv(w, w, dilation=4))
        self.target = nn.Linear(target_channels, w)  # the throw target joins the bottleneck
        self.fuse = conv(w, w, kernel=1)
        self.up = conv(2 * w, w // 2)
        self.fine = conv(w, w // 4)
        self.head = nn.Conv2d(w // 4, 1, 1)
        self.feature_channels = w

    def forward(self, x: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor]:
        s = self.stem(x)
        h = self.halfres(s)
        z = self.fuse(self.quarterres(h) + self.target(target_xy)[:, :, None, None])
        y = F.interpolate(z, size=h.shape[-2:], mode="bilinear", align_corners=False)
        y = self.up(y, h)  # (the convolution of their concatenation: ConvBNReLU)
        y = F.interpolate(y, size=s.shape[-2:], mode="bilinear", align_corners=False)
        return self.head(self.fine(y, s)), z

    def centre_logits(self, x: Tensor, target_xy: Tensor) -> Tensor:
        """forward's logit at the centre pixel of each odd-sized input (B,), in eval mode: the
        full-resolution layers (two thirds of a pass) computed only at the pixels the centre
        reads; the same value. A grasp patch's score needs its centre alone."""
        if self.training:
            raise RuntimeError("centre_logits: eval mode only (batch statistics need every pixel)")
        s = self.stem(x)
        h = self.halfres(s)
        z = self.fuse(self.quarterres(h) + self.target(target_xy)[:, :, None, None])
        c = x.shape[-1] // 2
        fine_in = torch.arange(c - 1, c + 2, device=x.device)  # the fine 3 x 3 convolution's inputs
        i0, i1, _ = bilinear_sources(h.shape[-1], s.shape[-1], fine_in)
        a, b = int(i0.min()), int(i1.max())  # rows (and columns) of `up`'s output those read
        up_in = torch.arange(a - 1, b + 2, device=x.device)
        if a < 1 or b + 2 > h.shape[-1]:  # (a patch too small for the shortcut)
            return self.forward(x, target_xy)[0][:, 0, c, c].float()
        y = self.up(bilinear_at(z, z.shape[-1], h.shape[-1], up_in), h[..., a - 1:b + 2, a - 1:b + 2],
                    padding=0)  # rows a..b
        y = bilinear_at(y, h.shape[-1], s.shape[-1], fine_in, offset=a)
        out = self.head(self.fine(y, s[..., c - 1:c + 2, c - 1:c + 2], padding=0))
        return out[:, 0, 0, 0].float()


def bilinear_sources(size_in: int, size_out: int, dst: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """The two source indices and the second one's weight of output positions `dst` of
    `F.interpolate(..., size=size_out, mode="bilinear", align_corners=False)` along one axis."""
    src = ((dst.double() + 0.5) * (size_in / size_out) - 0.5).clamp(min=0.0)
    i0 = src.floor().long().clamp(max=size_in - 1)
    i1 = (i0 + 1).clamp(max=size_in - 1)
    return i0, i1, (src - i0.double()).float()


def bilinear_at(x: Tensor, size_in: int, size_out: int, dst: Tensor, offset: int = 0) -> Tensor:
    """F.interpolate(x_full, size_out) (bilinear, align_corners False) of a square x_full
    `size_in` wide, at rows and columns `dst` (the same on both axes), where x holds x_full's
    rows and columns from `offset` on."""
    i0, i1, w1 = bilinear_sources(size_in, size_out, dst)
    i0, i1 = i0 - offset, i1 - offset
    w1 = w1.to(x.dtype)
    rows = x[..., i0, :] * (1 - w1)[:, None] + x[..., i1, :] * w1[:, None]
    return rows[..., i0] * (1 - w1) + rows[..., i1] * w1


class RotatedGraspNet(nn.Module):
    """Q_g for R rotations from one oriented FCN (see the module docstring).

    Q = q_max * sigmoid(logit): values in [0, q_max], q_max the largest return a grasp can
    have (the learner's reward scale); `logits` gives the raw values for a BCE loss.
    """

    def __init__(self, rotations: int, resolution: int = CGTLConfig.grasp_resolution,
                 width: int = CGTLConfig.grasp_width, use_color: bool = False, depth_scale: float = 0.05,
                 q_max: float = 1.0, patch: int = 79, wall_height: float = CGTLConfig.bin_wall_height):
        super().__init__()
        self.rotations = rotations
        self.resolution = resolution
        self.use_color = use_color
        self.depth_scale = depth_scale
        # The heightmap covers the bin's floor exactly; beyond it stand the walls. A rotated view
        # reaching past the heightmap sees them at their height (and black in colour), so a
        # grasp whose fingers would land on a wall looks like one: the network can learn it.
        self.wall_height = wall_height
        # odd, and wider than the receptive field (75 pixels): a patch's centre sees what the
        # whole map's pixel sees, so the Q trained on patches is the Q the policy acts on
        self.patch = patch
        self.register_buffer("q_max", torch.tensor(float(q_max)), persistent=True)
        self.fcn = OrientedGraspFCN(1 + (3 if use_color else 0), width)
        self.feature_channels = self.fcn.feature_channels

    def inputs(self, color: Tensor, depth: Tensor) -> Tensor:
        """Network channels, shifted so that zero (grid_sample's padding) is the walls'."""
        x = (depth - self.wall_height) / self.depth_scale
        return torch.cat([x, color], dim=1) if self.use_color else x

    def resample(self, x: Tensor, grid: Tensor | None = None) -> Tensor:
        """`inputs` resampled on `grid` (None: the R rotated views of each input), back to the
        network's scale (walls beyond the bin)."""
        out = (rotated_views(x, self.rotations, self.resolution) if grid is None else
               F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False))
        walls = torch.zeros(out.shape[1], dtype=out.dtype, device=out.device)
        walls[0] = self.wall_height / self.depth_scale  # the depth channel's; colour stays black
        return out + walls.view(1, -1, 1, 1)

    # ------------------------------------------------------------------ the whole map
    def views_per_pass(self, views: Tensor) -> int:
        """How many rotated views one pass of the FCN takes: on a CPU without gradients, as
        many as keep a full-resolution activation within `CPU_PASS_BYTES` (in cache); else all."""
        if views.device.type != "cpu" or torch.is_grad_enabled():
            return len(views)
        per_view = self.fcn.stem[0].out_channels * views.shape[-2] * views.shape[-1] * views.element_size()
        return min(len(views), max(1, CPU_PASS_BYTES // per_view))

    def view_logits(self, color: Tensor, depth: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor]:
        """Logits (B R, 1, S, S) of the R rotated views, and rotation 0's features (B, F, S/4, S/4)."""
        b, r = depth.shape[0], self.rotations
        rotated = self.resample(self.inputs(color, depth))
        targets = target_xy.repeat_interleave(r, dim=0)
        chunk = self.views_per_pass(rotated)
        if chunk >= len(rotated):
            out, features = self.fcn(rotated, targets)
        else:  # a few views a pass: their activations stay in cache (the same values)
            passes = [self.fcn(rotated[i:i + chunk], targets[i:i + chunk]) for i in range(0, len(rotated), chunk)]
            out, features = torch.cat([p[0] for p in passes]), torch.cat([p[1] for p in passes])
        return out, features.view(b, r, *features.shape[1:])[:, 0]

    # grid_sample's zero padding would read "logit 0" outside the rotated view: pad with
    # a very low logit instead (a grasp the network never saw is no grasp)
    OUTSIDE_LOGIT = -20.0

    def logits(self, color: Tensor, depth: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor]:
        """Logits (B, R, H, W) at the input's resolution, and rotation 0's features."""
        b, _, h, w = depth.shape
        out, features = self.view_logits(color, depth, target_xy)
        # (in float32: under bfloat16 autocast, Q_g keeps the resolution an argmax needs)
        low = self.OUTSIDE_LOGIT
        q = unrotated_maps(out.float() - low, self.rotations, h, w) + low
        return q.view(b, self.rotations, h, w), features

    def window_maps(self, color: Tensor, depth: Tensor, target_xy: Tensor, origin: Tensor,
                    size: int) -> tuple[Tensor, Tensor]:
        """Q_g (B, R, size, size) on square windows of the map, top-left pixels `origin` (B, 2)
        = (u, v) (past the map's edge, its edge repeated), and rotation 0's features: the
        views turned back only where the windows are (what MTC-Net reads at a grasp pixel;
        the whole maps' turning back, sigmoid and copies were a fifth of a throw update)."""
        b, _, h, w = depth.shape
        r, low = self.rotations, self.OUTSIDE_LOGIT
        out, features = self.view_logits(color, depth, target_xy)
        out = out.float() - low
        back = rotation_grids(r, h, w, inverse=True, device=out.device)
        steps = torch.arange(size, device=out.device)
        windows = []
        for i, (u, v) in enumerate(origin.tolist()):
            if 0 <= v <= h - size and 0 <= u <= w - size:
                grid = back[:, v:v + size, u:u + size]
            else:
                grid = back[:, (v + steps).clamp(0, h - 1)][:, :, (u + steps).clamp(0, w - 1)]
            windows.append(F.grid_sample(out[i * r:(i + 1) * r], grid, mode="bilinear", padding_mode="zeros",
                                         align_corners=False)[:, 0])
        return self.q_max * torch.sigmoid(torch.stack(windows) + low), features

    def forward(self, color: Tensor, depth: Tensor, target_xy: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(Q_g (B, R, H, W), image features G_u (B, F, h, w), G_p None)."""
        logits, features = self.logits(color, depth, target_xy)
        return self.q_max * torch.sigmoid(logits), features, None

    # ------------------------------------------------------------------ one grasp each
    def patch_logits(self, color: Tensor, depth: Tensor, target_xy: Tensor, pixel: Tensor,
                     angle: Tensor, mirror: Tensor | None = None) -> Tensor:
        """Logit of grasps (B,) at `pixel` (B, 2) = (u, v) of the input with the fingers closing
        along world angle `angle` (B,), from the rotated patch the network sees there;
        `mirror` (B,) flips a patch across the closing axis (the mirrored scene's grasp)."""
        _, _, h, w = depth.shape
        centre = torch.stack([(2 * pixel[:, 0].float() + 1) / w - 1, (2 * pixel[:, 1].float() + 1) / h - 1], dim=1)
        scale = self.patch / self.resolution
        theta = rotation_thetas(angle.float(), scale, centre)
        if mirror is not None:  # y -> -y in the patch: the second column changes sign
            theta[:, :, 1] = theta[:, :, 1] * torch.where(mirror, -1.0, 1.0)[:, None]
        grid = F.affine_grid(theta, (len(angle), 1, self.patch, self.patch), align_corners=False)
        crops = self.resample(self.inputs(color, depth), grid)
        if not self.training and not torch.is_grad_enabled():  # (a decision's re-ranking)
            return self.fcn.centre_logits(crops, target_xy)
        out, _ = self.fcn(crops, target_xy)
        c = self.patch // 2
        return out[:, 0, c, c].float()

    def q_at(self, color: Tensor, depth: Tensor, target_xy: Tensor, action: Tensor) -> Tensor:
        """Q of executed grasps, action (B, 3) = (u, v, rotation)."""
        angle = action[:, 2].float() * (math.pi / self.rotations)
        return self.q_max * torch.sigmoid(self.patch_logits(color, depth, target_xy, action[:, :2], angle))
