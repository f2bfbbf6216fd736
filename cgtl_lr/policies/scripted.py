"""Policies that need no training: the paper's heuristic grasping, and uniform random.

`HeuristicPolicy` is what the paper uses to collect ARE-Net data (Section III-D): pick an
object in the heightmap at random, grasp near its middle across its narrow side, and throw
with the ideal projectile (no drag). `RandomPolicy` samples the action space. Both use only
what a real robot sees (the heightmap, the measured mass) plus the cell's throw geometry.

The heuristic's throw can also use another reference and explore around it, for recording data
that teaches throwing: `throw_reference` is `ideal` (the paper's), `ltr` (ARE-Net's k through
PE-AD, `cgtl_lr.policies.ltr`) or `true_k` (the held object's own calibrated k, simulator
only: the best a k-estimate can do), and `speed_noise` adds a uniform compensation
v_c in [-speed_noise, speed_noise] m/s to the reference speed v_r.
"""

from __future__ import annotations

import cv2
import numpy as np

import math

from cgtl_lr.physics import release_speed
from cgtl_lr.policies.base import GraspDecision, ThrowDecision
from cgtl_lr.rollout.attempt import SIM_CALIBRATED_K
from cgtl_lr.sim.config import BinConfig, CameraConfig, GraspConfig, GripperConfig


def object_regions(height: np.ndarray, min_height: float = 0.004, min_area: int = 30):
    """Connected regions of the heightmap standing above the bin floor, largest first."""
    mask = (np.asarray(height) > min_height).astype(np.uint8)
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    regions = [(i, stats[i, cv2.CC_STAT_AREA], centroids[i]) for i in range(1, count)
               if stats[i, cv2.CC_STAT_AREA] >= min_area]
    regions.sort(key=lambda r: -r[1])
    return labels, regions


def principal_angle(ys: np.ndarray, xs: np.ndarray) -> float:
    """Direction of the region's long axis in the world xy plane [rad].

    Heightmap rows grow with -y, so the image angle flips sign in world terms.
    """
    if len(xs) < 3:
        return 0.0
    cov = np.cov(np.stack([xs, -ys]).astype(float))
    w, v = np.linalg.eigh(cov)
    major = v[:, np.argmax(w)]
    return float(np.arctan2(major[1], major[0]))


def finger_clearance(height: np.ndarray, pixel, angle: float, resolution: float,
                     open_width: float = 0.085, finger_size=(0.010, 0.022)) -> float:
    """Highest heightmap point under the two open fingers of a grasp at `pixel`, `angle`.

    The fingers sit `open_width / 2` either side of the grasp point along the closing axis
    (world angle `angle`); a finger footprint outside the heightmap is over the bin wall
    (returned as +inf). Comparing this with the fingertip height tells whether the fingers
    would land on a neighbour instead of reaching down beside the object.
    """
    size = height.shape[0]
    u, v = pixel
    axis = np.array([np.cos(angle), -np.sin(angle)])  # image coordinates (rows grow with -y)
    across = np.array([axis[1], -axis[0]])
    half_t = finger_size[0] / 2 / resolution
    half_w = finger_size[1] / 2 / resolution
    offset = (open_width / 2 + finger_size[0] / 2) / resolution
    worst = 0.0
    for side in (-1.0, 1.0):
        centre = np.array([u, v], float) + side * offset * axis
        ts, ws = np.meshgrid(np.linspace(-half_t, half_t, 3), np.linspace(-half_w, half_w, 5))
        pts = centre + ts.ravel()[:, None] * axis + ws.ravel()[:, None] * across
        cols, rows = np.round(pts[:, 0]).astype(int), np.round(pts[:, 1]).astype(int)
        if cols.min() < 0 or rows.min() < 0 or cols.max() >= size or rows.max() >= size:
            return float("inf")
        worst = max(worst, float(height[rows, cols].max()))
    return worst


THROW_REFERENCES = ("ideal", "ltr", "true_k")
MAX_SPEED_NOISE = 1.0  # m/s: wider exploration throws mostly out of the box


class HeuristicPolicy:
    """Random object, grasp at its middle with the fingers closing across its long axis.

    For recording data a learner can rank grasps from, it can explore around its choice:
    `explore_random` is the share of grasps at a uniformly random pixel of the chosen object
    with a random rotation, `explore_rotation` the share of the others at a random rotation,
    and `explore_jitter_px` more pixel jitter around the object's middle. All 0: the paper's
    heuristic, unchanged.
    """

    name = "heuristic"

    # The defaults are the cell's (cgtl_lr.sim.config); a scene that changes them passes its own.
    def __init__(self, rotations: int = GraspConfig.rotations, jitter_px: float = 4.0,
                 seed: int | None = None,
                 resolution: float = BinConfig.inner_size / CameraConfig.heightmap_size,
                 grasp_depth: float = GraspConfig.depth_below_surface,
                 open_width: float = GripperConfig.open_width, explore_random: float = 0.0,
                 explore_rotation: float = 0.0, explore_jitter_px: float = 0.0,
                 speed_noise: float = 0.0, throw_reference: str = "ideal", ltr=None):
        for name, share in (("explore_random", explore_random), ("explore_rotation", explore_rotation)):
            if not 0.0 <= share <= 1.0:
                raise ValueError(f"policy.{name}: expected a share in [0, 1], got {share!r}")
        if not explore_jitter_px >= 0.0:
            raise ValueError(f"policy.explore_jitter_px: expected pixels >= 0, got {explore_jitter_px!r}")
        if not (isinstance(speed_noise, (int, float)) and 0.0 <= speed_noise <= MAX_SPEED_NOISE):
            raise ValueError(f"policy.speed_noise: expected a half-width in m/s in [0, "
                             f"{MAX_SPEED_NOISE:g}], got {speed_noise!r}")
        if throw_reference not in THROW_REFERENCES:
            raise ValueError(f"policy.throw_reference: expected one of {list(THROW_REFERENCES)}, "
                             f"got {throw_reference!r}")
        if throw_reference == "ltr" and ltr is None:
            raise ValueError("policy.are_net_path: --policy.throw_reference=ltr needs an ARE-Net "
                             "checkpoint directory (cgtl-train --config policies/are_net.yaml)")
        self.speed_noise, self.throw_reference, self.ltr = float(speed_noise), throw_reference, ltr
        self.rotations = rotations
        self.jitter_px = jitter_px
        self.rng = np.random.default_rng(seed)
        self.speed_rng = self._speed_rng(seed)
        self.resolution = resolution  # metres per heightmap pixel
        self.grasp_depth = grasp_depth  # fingertips go this far below the local top
        self.open_width = open_width
        self.explore_random = explore_random
        self.explore_rotation = explore_rotation
        self.explore_jitter_px = explore_jitter_px

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
            self.speed_rng = self._speed_rng(seed)

    @staticmethod
    def _speed_rng(seed: int | None) -> np.random.Generator:
        """The speed exploration's own stream: the grasps stay those of the same seed."""
        return np.random.default_rng(None if seed is None else [int(seed), 1])

    def _choose_grasp(self, height: np.ndarray) -> GraspDecision:
        labels, regions = object_regions(height)
        size = height.shape[0]
        if not regions:  # nothing visible: probe the middle of the bin
            return GraspDecision((size // 2, size // 2), 0)
        label, _, _ = regions[int(self.rng.integers(len(regions)))]
        ys, xs = np.nonzero(labels == label)
        if self.explore_random > 0 and self.rng.random() < self.explore_random:
            i = int(self.rng.integers(len(xs)))
            return GraspDecision((int(xs[i]), int(ys[i])), int(self.rng.integers(self.rotations)))
        # Grasp near the region's middle: the closest region pixel to its centroid, jittered.
        centre = np.array([xs.mean(), ys.mean()]) + self.rng.normal(0, self.jitter_px, 2)
        if self.explore_jitter_px > 0:
            centre += self.rng.normal(0, self.explore_jitter_px, 2)
        nearest = int(np.argmin((xs - centre[0]) ** 2 + (ys - centre[1]) ** 2))
        u, v = int(xs[nearest]), int(ys[nearest])
        if self.explore_rotation > 0 and self.rng.random() < self.explore_rotation:
            return GraspDecision((u, v), int(self.rng.integers(self.rotations)))
        closing = principal_angle(ys, xs) + np.pi / 2  # fingers close across the long axis
        step = np.pi / self.rotations
        preferred = int(np.round((closing % np.pi) / step)) % self.rotations
        # Of the rotations whose open fingers land clear of neighbours and walls, take the one
        # nearest the preferred angle; if none is clear, keep the preferred one.
        top = float(height[max(0, v - 6):v + 7, max(0, u - 6):u + 7].max())
        tip = max(top - max(self.grasp_depth, 0.6 * top), 0.0)  # as the grasp primitive does
        order = sorted(range(self.rotations),
                       key=lambda r: min((r - preferred) % self.rotations, (preferred - r) % self.rotations))
        clearances = {r: finger_clearance(height, (u, v), r * step, self.resolution, self.open_width)
                      for r in order}
        for r in order:
            if clearances[r] <= tip + 0.005:
                return GraspDecision((u, v), r)
        # Nothing is clear: take the least obstructed angle (nearest the preferred on ties).
        return GraspDecision((u, v), min(order, key=lambda r: clearances[r]))

    def choose_speed(self, geometry: dict, mass: float) -> float:
        """The ideal projectile's speed: PE-AD without drag (NaN where no speed reaches)."""
        return float(release_speed(geometry["distance"], geometry["height"], 1.0, 0.0, geometry["elevation"]))

    # The GraspThrowPolicy protocol (cgtl_lr.policies.base).
    def choose_grasp(self, observation) -> GraspDecision:
        """A grasp from an env observation (or directly from a depth heightmap)."""
        height = observation["depth"][..., 0] if isinstance(observation, dict) else observation
        return self._choose_grasp(np.asarray(height))

    def reference_speed(self, observation: dict, grasp: GraspDecision | None, geometry: dict) -> float:
        """v_r of `throw_reference` (NaN where no speed reaches the target)."""
        mass = float(np.asarray(observation["mass"]).reshape(-1)[0])
        if self.throw_reference == "ideal":
            return self.choose_speed(geometry, mass)
        if self.throw_reference == "true_k":
            if SIM_CALIBRATED_K not in observation:
                raise ValueError("policy.throw_reference: true_k needs the simulator's object "
                                 "(a throw observation with sim.calibrated_k)")
            k = float(observation[SIM_CALIBRATED_K])
            return float(release_speed(geometry["distance"], geometry["height"], max(mass, 1e-3), k,
                                       geometry["elevation"]))
        pixel = grasp.pixel if grasp is not None else (observation["depth"].shape[1] // 2,) * 2
        return self.ltr.reference(observation, mass, pixel, geometry,
                                  mask=observation.get("grasp_mask")).speed

    def choose_throw(self, observation: dict, grasp: GraspDecision, geometry: dict) -> ThrowDecision:
        v_r = self.reference_speed(observation, grasp, geometry)
        if not math.isfinite(v_r):  # the reference reaches nowhere: fall back to the ideal one
            v_r = self.choose_speed(geometry, float(np.asarray(observation["mass"]).reshape(-1)[0]))
        v_c = float(self.speed_rng.uniform(-self.speed_noise, self.speed_noise)) if self.speed_noise > 0 else 0.0
        return ThrowDecision(speed=max(v_r + v_c, 0.05), reference_speed=v_r, compensation_speed=v_c)

    def act(self, observation: dict, geometry: dict) -> dict:
        """One env action for the current phase (Gymnasium dict action)."""
        if int(observation["phase"]) == 0:
            g = self.choose_grasp(observation)
            return {"grasp_pixel": np.array(g.pixel), "rotation": g.rotation,
                    "speed": np.zeros(1, np.float32)}
        v = self.choose_throw(observation, None, geometry).speed
        return {"grasp_pixel": np.zeros(2, int), "rotation": 0, "speed": np.array([v], np.float32)}


class RandomPolicy(HeuristicPolicy):
    """Uniform grasp pixel and rotation; release speed uniform in [0.5, 2.5] m/s (v_r = it)."""

    name = "random"

    def _choose_grasp(self, height: np.ndarray) -> GraspDecision:
        size = height.shape[0]
        return GraspDecision((int(self.rng.integers(size)), int(self.rng.integers(size))),
                           int(self.rng.integers(self.rotations)))

    def choose_speed(self, geometry: dict, mass: float) -> float:
        return float(self.rng.uniform(0.5, 2.5))
