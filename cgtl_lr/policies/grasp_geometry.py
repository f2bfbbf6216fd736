"""Which top-down grasps the open fingers can reach: a collision check on the heightmap.

A grasp at pixel (u, v) with the fingers closing along phi lowers two finger pads, half the
opening either side of (u, v) along phi, to the fingertip height the grasp primitive goes to
(below the local top by `depth_below_surface`, or `depth_fraction` of it for a tall object).
Where the heightmap under a pad's footprint stands higher than that, the pad lands on a
neighbour or a wall instead: the grasp cannot close around the object. The scripted heuristic
checks its one candidate this way (`scripted.finger_clearance`); `clear_grasps` checks every
pixel and rotation at once, for a learned policy to rank only grasps the fingers can make
(as grasp samplers of learned grasping do, e.g. Dex-Net's collision-checked candidates).
"""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F
from torch import Tensor

from cgtl_lr.policies.image_filters import max_filter2d


def rotation_thetas(angles: Tensor, scale: float = 1.0, centre: Tensor | None = None) -> Tensor:
    """affine_grid matrices (N, 2, 3) sampling a grid whose x axis is the image direction
    (cos a, -sin a), `scale` times the input's extent, around `centre` (N, 2) in normalised
    coordinates (default: the image centre)."""
    c, s = torch.cos(angles), torch.sin(angles)
    theta = torch.stack([torch.stack([c, s], dim=-1), torch.stack([-s, c], dim=-1)], dim=-2) * scale
    t = torch.zeros(len(angles), 2, 1, dtype=angles.dtype, device=angles.device) if centre is None \
        else centre[..., None]
    return torch.cat([theta, t], dim=-1)


def rotation_grids(rotations: int, height: int, width: int, inverse: bool = False,
                   device: torch.device | str = "cpu") -> Tensor:
    """affine_grid (R, H, W, 2) of the R views at angles pi i / R (`rotation_thetas`), or with
    `inverse` the grids that turn them back; computed once a shape and device (they are
    constants: a decision would spend ~15 ms recomputing them on a CPU)."""
    return _cached_grids(rotations, height, width, inverse, str(device))


@functools.lru_cache(maxsize=32)
def _cached_grids(rotations: int, height: int, width: int, inverse: bool, device: str) -> Tensor:
    # usable under autograd as well, and float32 under any autocast (a cached constant)
    with torch.inference_mode(False), torch.no_grad(), torch.autocast(torch.device(device).type, enabled=False):
        angles = torch.arange(rotations, device=device, dtype=torch.float32) * (math.pi / rotations)
        return F.affine_grid(rotation_thetas(-angles if inverse else angles), (rotations, 1, height, width),
                             align_corners=False)


def rotated_views(x: Tensor, rotations: int, resolution: int) -> Tensor:
    """(B R, C, resolution, resolution) views of x (B, C, H, W) at the R angles of
    `rotation_grids`, bilinear with zero padding: one sampling call on the stacked grids, not
    R copies of x."""
    b, c = x.shape[:2]
    grid = rotation_grids(rotations, resolution, resolution, device=x.device)
    stacked = grid.reshape(1, rotations * resolution, resolution, 2).expand(b, -1, -1, -1)
    out = F.grid_sample(x, stacked, mode="bilinear", padding_mode="zeros", align_corners=False)
    return out.view(b, c, rotations, resolution, resolution).transpose(1, 2).reshape(
        b * rotations, c, resolution, resolution)


def unrotated_maps(views: Tensor, rotations: int, height: int, width: int, mode: str = "bilinear") -> Tensor:
    """(B R, C, height, width): the views (B R, C, h, w) of `rotated_views` turned back onto
    the input's grid (zero where a view did not reach)."""
    back = rotation_grids(rotations, height, width, inverse=True, device=views.device)
    b = len(views) // rotations
    return F.grid_sample(views, back if b == 1 else back.repeat(b, 1, 1, 1), mode=mode, padding_mode="zeros",
                         align_corners=False)


FINGER_SIZE = (0.010, 0.022)  # m: a pad's footprint, along and across the closing axis
CLEARANCE_MARGIN = 0.005  # m the footprint may stand above the fingertips (soft contact)


def clear_grasps(depth: Tensor, rotations: int, bin_size: float, *, open_width: float,
                 grasp_depth: float, depth_fraction: float, wall_height: float,
                 resolution: int = 112, finger_size: tuple[float, float] = FINGER_SIZE,
                 margin: float = CLEARANCE_MARGIN) -> Tensor:
    """(B, R, H, W) bool: the grasps whose open fingers reach their depth clear of everything.

    depth: (B, 1, H, W) heights above the bin floor [m] over a square bin `bin_size` wide;
    beyond it stand walls `wall_height` high. Checked on `resolution`-pixel rotated views.
    """
    b, _, h, w = depth.shape
    view = rotated_views(depth - wall_height, rotations, resolution) + wall_height
    px = bin_size / resolution  # metres a pixel of the view
    along = max(1, round(finger_size[0] / px)) | 1
    across = max(1, round(finger_size[1] / px)) | 1
    pads = max_filter2d(view, (across, along))
    offset = round((open_width / 2 + finger_size[0] / 2) / px)
    padded = F.pad(pads, (offset, offset, 0, 0), value=wall_height)
    footprint = torch.maximum(padded[..., :, :-2 * offset], padded[..., :, 2 * offset:])  # x -+ offset
    top = max_filter2d(view, 7)
    tip = torch.clamp(top - torch.maximum(torch.full_like(top, grasp_depth), depth_fraction * top), min=0.0)
    clear = (footprint <= tip + margin).float()
    return unrotated_maps(clear, rotations, h, w, mode="nearest").view(b, rotations, h, w) > 0.5
