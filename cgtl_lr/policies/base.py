"""What every grasp-throw policy offers the recorder, the evaluator and the env loop.

A policy sees what a real cell sees: the env observation (colour and depth heightmaps, the
target, and after the grasp the measured mass and wrench) and the cell's throw geometry
(release point, distance and height to the target, release angle: `env.throw_geometry()`).
Its decisions are the attempt record's own types (`cgtl_lr.rollout.attempt`).
"""

from __future__ import annotations

from typing import Protocol

from cgtl_lr.rollout.attempt import GraspDecision, ThrowDecision

__all__ = ["GraspDecision", "GraspThrowPolicy", "ThrowDecision"]


class GraspThrowPolicy(Protocol):
    name: str

    def reset(self, seed: int | None = None) -> None: ...

    def choose_grasp(self, observation: dict) -> GraspDecision: ...

    def choose_throw(self, observation: dict, grasp: GraspDecision, geometry: dict) -> ThrowDecision: ...
