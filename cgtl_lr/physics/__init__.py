"""Physics models for throwing: the projectile equation with linear air drag (PE-AD)."""

from .pead import (
    GRAVITY,
    NoSolution,
    drag_coefficient,
    drag_coefficient_with_reason,
    flight_time,
    landing_distance,
    release_speed,
    release_speed_with_reason,
    trajectory,
)
from .lever import held_release

__all__ = [
    "GRAVITY",
    "NoSolution",
    "drag_coefficient",
    "drag_coefficient_with_reason",
    "flight_time",
    "held_release",
    "landing_distance",
    "release_speed",
    "release_speed_with_reason",
    "trajectory",
]
