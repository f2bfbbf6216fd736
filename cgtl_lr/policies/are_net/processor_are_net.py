"""Turn recorded attempts (or a live observation) into ARE-Net's input tensors."""

from __future__ import annotations

import numpy as np
import torch

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.loading import Attempts
from cgtl_lr.policies.are_net.modeling_are_net import K_LABEL, MASK


def images_to_tensors(color: np.ndarray, depth: np.ndarray, device="cpu") -> tuple[torch.Tensor, torch.Tensor]:
    """color (B, H, W, 3) uint8 -> (B, 3, H, W) in [0, 1]; depth (B, H, W) metres -> (B, 1, H, W)."""
    c = torch.from_numpy(np.ascontiguousarray(color)).to(device).permute(0, 3, 1, 2).float() / 255.0
    d = torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32)).to(device).unsqueeze(1)
    return c, d


def batch_from_attempts(attempts: Attempts, rows: np.ndarray, labels: np.ndarray | None = None,
                        device="cpu") -> dict[str, torch.Tensor]:
    color, depth = images_to_tensors(attempts.images[S.COLOR][rows], attempts.images[S.DEPTH][rows], device)
    batch = {
        S.COLOR: color, S.DEPTH: depth,
        S.MASS: torch.as_tensor(attempts.column(S.MASS)[rows], dtype=torch.float32, device=device).reshape(-1),
        S.ACTION: torch.as_tensor(attempts.column(S.ACTION)[rows], dtype=torch.float32, device=device),
    }
    if MASK in attempts.images:
        batch[MASK] = torch.as_tensor(attempts.images[MASK][rows].astype(np.float32), device=device).unsqueeze(1)
    if labels is not None:
        batch[K_LABEL] = torch.as_tensor(labels[rows], dtype=torch.float32, device=device)
    return batch


def observation_batch(observation: dict, mass: float, device="cpu") -> dict[str, torch.Tensor]:
    """One env observation (color (H, W, 3), depth (H, W, 1)) as a batch of one."""
    color, depth = images_to_tensors(observation["color"][None], observation["depth"][None, ..., 0], device)
    return {S.COLOR: color, S.DEPTH: depth,
            S.MASS: torch.tensor([float(mass)], dtype=torch.float32, device=device)}


def dihedral(batch: dict[str, torch.Tensor], quarter_turns: int, flip: bool) -> dict[str, torch.Tensor]:
    """The batch seen rotated by `quarter_turns` x 90 degrees (then mirrored left-right when
    `flip`): an object's air resistance does not depend on how it lies in the bin, so every
    heightmap of a training attempt also teaches the seven other poses (data augmentation)."""
    out = dict(batch)
    image_keys = [k for k in (S.COLOR, S.DEPTH, MASK) if k in batch]
    for key in image_keys:
        x = torch.rot90(batch[key], quarter_turns, dims=(-2, -1))
        out[key] = torch.flip(x, dims=(-1,)) if flip else x
    if S.ACTION in batch:  # the grasp pixel (u, v) = (column, row) moves with the image
        width = batch[S.COLOR].shape[-1]
        action = batch[S.ACTION].clone()
        u, v = action[:, 0].clone(), action[:, 1].clone()
        for _ in range(quarter_turns % 4):  # rot90 counter-clockwise: (u, v) -> (v, W-1-u)
            u, v = v, (width - 1) - u
        if flip:
            u = (width - 1) - u
        action[:, 0], action[:, 1] = u, v
        out[S.ACTION] = action
    return out
