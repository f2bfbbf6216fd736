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
    if b == 1:
        return F.grid_sample(views, back, mode=mode, padding_mode="zeros", align_corners=False)
    # several states: each rotation's views of all states as channels of one sample, so each
    # grid is read once (repeating the grids copied 7 MB a state: 12 ms an update of 8 throws)
    c, h, w = views.shape[1:]
    stacked = views.view(b, rotations, c, h, w).transpose(0, 1).reshape(rotations, b * c, h, w)
    out = F.grid_sample(stacked, back, mode=mode, padding_mode="zeros", align_corners=False)
    return out.view(rotations, b, c, height, width).transpose(0, 1).reshape(b * rotations, c, height, width)


def unrotated_masks(views: Tensor, rotations: int, height: int, width: int) -> Tensor:
    """(B R, 1, height, width) bool: boolean views (B R, 1, h, w) turned back as
    `unrotated_maps(..., mode="nearest")` turns them (False where a view did not reach), as one
    gather from each output pixel's source pixel (a third of the sampling's time on a CPU)."""
    b = len(views) // rotations
    h, w = views.shape[-2:]
    source = _nearest_sources(rotations, h, w, height, width, str(views.device))
    if source is None:
        return unrotated_maps(views.float(), rotations, height, width, mode="nearest") > 0.5
    flat = torch.cat([views.reshape(b, -1), torch.zeros(b, 1, dtype=views.dtype, device=views.device)], dim=1)
    # one state at a time, as uint8: 2x bool indexing's speed (along a 2-D tensor's dim 1, 8x slower)
    picked = torch.stack([torch.index_select(row, 0, source) for row in flat.view(torch.uint8)])
    return picked.view(torch.bool).view(b * rotations, 1, height, width)


@functools.lru_cache(maxsize=8)
def _nearest_sources(rotations: int, h: int, w: int, height: int, width: int, device: str) -> Tensor | None:
    """(R, height, width) flat index into the R views (h, w) that nearest-neighbour
    `unrotated_maps` reads each output pixel from (R h w where it reads the zero padding),
    found by sampling the indices themselves with the same grids; None where float32 cannot
    hold the indices exactly."""
    n = rotations * h * w
    if n >= 2 ** 24:
        return None
    with torch.inference_mode(False), torch.no_grad():
        index = torch.arange(1, n + 1, dtype=torch.float32, device=device).view(rotations, 1, h, w)
        found = unrotated_maps(index, rotations, height, width, mode="nearest")[:, 0].round().long() - 1
        return torch.where(found < 0, torch.full_like(found, n), found).flatten()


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
    return unrotated_masks(footprint <= tip + margin, rotations, h, w).view(b, rotations, h, w)
