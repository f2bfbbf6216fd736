"""LTR, the learning-based throw reference (paper II-D): ARE-Net's k and PE-AD.

Given an observation (the heightmaps before the grasp), the measured mass, the grasp (its
pixel and, once lifted, the object's mask) and the throw geometry toward the target, LTR
returns the reference release speed v_r = release_speed(distance, height, m, k, angle) with k
the ARE-Net ARC-map averaged over the grasped object. The CGTL policies throw with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from cgtl_lr.physics import release_speed_with_reason
from cgtl_lr.policies.are_net.modeling_are_net import AreNetPolicy
from cgtl_lr.policies.are_net.processor_are_net import observation_batch


def lying_centre_height(depth: np.ndarray, mask: np.ndarray | None, ring_px: int = 3) -> float:
    """Half the grasped object's height [m] in the heightmap before the grasp: where its centre
    is when it lies on a floor. Its top is the 90th percentile of the heights under its `mask`,
    what it lay on the 25th percentile of a `ring_px` ring around it; 0 without a mask."""
    if mask is None or not np.any(mask):
        return 0.0
    from scipy.ndimage import binary_dilation

    depth = np.asarray(depth, float).reshape(np.shape(mask))
    inside = np.asarray(mask) > 0
    ring = binary_dilation(inside, iterations=ring_px) & ~inside
    support = float(np.percentile(depth[ring], 25)) if np.any(ring) else 0.0
    return 0.5 * max(0.0, float(np.percentile(depth[inside], 90)) - support)


@dataclass
class ThrowReference:
    speed: float  # v_r [m/s]; NaN where no speed reaches the target (see reason)
    k: float  # the object's air-resistance coefficient ARE-Net estimated [N s/m]
    reason: int  # cgtl_lr.physics.NoSolution code (0 = OK)


class LearnedThrowReference:
    def __init__(self, are_net: AreNetPolicy):
        self.are_net = are_net

    @property
    def device(self):
        return next(self.are_net.parameters()).device

    @torch.no_grad()
    def object_k(self, observation: dict, mass: float, grasp_pixel, mask: np.ndarray | None = None,
                 features: torch.Tensor | None = None) -> float:
        """k of the grasped object; `features` are ARE-Net's image features k_u of this
        observation when the caller has them already (they are computed otherwise)."""
        if features is None:
            batch = observation_batch(observation, mass, self.device)
            features = self.are_net.image_features(batch["observation.images.color"],
                                                   batch["observation.images.depth"])
        size = np.asarray(observation["color"]).shape[:2]
        m = None if mask is None else torch.as_tensor(np.asarray(mask, np.float32), device=self.device)[None, None]
        pixel = torch.tensor([tuple(grasp_pixel)], dtype=torch.float32, device=self.device)
        mass_t = torch.tensor([float(mass)], dtype=torch.float32, device=self.device)
        return float(self.are_net.object_k_from_features(features, mass_t, size, m, pixel)[0])

    def reference(self, observation: dict, mass: float, grasp_pixel, geometry: dict,
                  mask: np.ndarray | None = None, features: torch.Tensor | None = None) -> ThrowReference:
        """v_r for throwing the grasped object toward the target `geometry` describes."""
        k = self.object_k(observation, mass, grasp_pixel, mask, features)
        speed, reason = release_speed_with_reason(geometry["distance"], geometry["height"],
                                                  max(float(mass), 1e-3), k, geometry["elevation"])
        return ThrowReference(float(speed), k, int(reason))
