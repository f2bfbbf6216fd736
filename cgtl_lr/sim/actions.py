"""The primitives' action contract: what a grasp (u, v, rotation) and a release speed may be.

Validation runs before anything moves, so a bad action leaves the cell as it was; the
`InvalidAction` message names the field and the range it expects.
"""

from __future__ import annotations

import math

import numpy as np

from cgtl_lr.sim.config import SceneConfig


class InvalidAction(ValueError):
    """An action outside its declared range; the message names the field."""


def validate_grasp_action(config: SceneConfig, pixel, rotation_index) -> tuple[int, int, int]:
    """(u, v, rotation index) as integers inside the heightmap and the rotation set."""
    size = config.camera.heightmap_size
    rotations = config.grasp.rotations
    try:
        u, v = (int(x) for x in pixel)
    except (TypeError, ValueError):
        raise InvalidAction(f"grasp pixel: expected two integers (u, v), got {pixel!r}") from None
    if not (0 <= u < size and 0 <= v < size) or any(
            isinstance(x, float) and not math.isfinite(x) for x in pixel):
        raise InvalidAction(
            f"grasp pixel: expected (u, v) with 0 <= u, v < {size}, got {tuple(pixel)}")
    if isinstance(rotation_index, float) and not math.isfinite(rotation_index):
        raise InvalidAction(f"rotation index: expected an integer in [0, {rotations - 1}], got {rotation_index}")
    r = int(rotation_index)
    if r != rotation_index or not 0 <= r < rotations:
        raise InvalidAction(
            f"rotation index: expected an integer in [0, {rotations - 1}], got {rotation_index!r}")
    return u, v, r


def rotation_angle(config: SceneConfig, index: int) -> float:
    """phi_i = i * pi / rotations: the finger closing axis in the world xy plane [rad]."""
    return np.pi * index / config.grasp.rotations


def validate_speed(speed) -> float:
    """A release speed as a finite float > 0 [m/s]."""
    try:
        value = float(speed)
    except (TypeError, ValueError):
        raise InvalidAction(f"release speed: expected a number in m/s, got {speed!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise InvalidAction(f"release speed: expected a finite speed > 0 m/s, got {speed!r}")
    return value
