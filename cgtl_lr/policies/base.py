"""What every grasp-throw policy offers the recorder, the evaluator and the env loop.

A policy sees what a real cell sees: the env observation (colour and depth heightmaps, the
target, and after the grasp the measured mass and wrench) and the cell's throw geometry
(release point, distance and height to the target, release angle: `env.throw_geometry()`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass
class GraspDecision:
    pixel: tuple[int, int]  # (u, v) = (column, row) in the heightmap
    rotation: int  # index i of phi = i * 180 / rotations degrees


@dataclass
class ThrowDecision:
    speed: float  # ||v|| = v_r + v_c [m/s]
    reference_speed: float  # v_r
    compensation_speed: float = 0.0  # v_c


class GraspThrowPolicy(Protocol):
    name: str

    def reset(self, seed: int | None = None) -> None: ...

    def choose_grasp(self, observation: dict) -> GraspDecision: ...

    def choose_throw(self, observation: dict, grasp: GraspDecision, geometry: dict) -> ThrowDecision: ...
