"""One grasp-throw attempt as one dataset frame, feature by feature (datasets/specs/*.yaml)."""

from __future__ import annotations

import math

import numpy as np

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.rewards import RewardConfig, grasp_reward, throw_performance
from cgtl_lr.policies.base import GraspDecision, ThrowDecision
from cgtl_lr.sim.calibration import fitted_linear_k
from cgtl_lr.sim.simulator import GraspResult, ThrowResult

NAN = float("nan")


def _f32(*values) -> np.ndarray:
    return np.asarray(values, dtype=np.float32).reshape(-1)


def _vec(value, n: int) -> np.ndarray:
    if value is None:
        return np.full(n, np.nan, np.float32)
    return np.asarray(value, dtype=np.float32).reshape(n)


def attempt_frame(*, color: np.ndarray, height: np.ndarray, landing_before: np.ndarray,
                  landing_after: np.ndarray, target: np.ndarray, target_compartment: int,
                  decision: GraspDecision, grasp: GraspResult | None,
                  throw_decision: ThrowDecision | None, throw: ThrowResult | None,
                  release_angle: float, reward_cfg: RewardConfig, done: bool, valid: bool = True,
                  task: str) -> dict:
    """The robot-side features of one attempt (what a real cell records too)."""
    size = height.shape[0]
    grasped = bool(valid and grasp is not None and grasp.success)
    thrown = bool(grasped and throw is not None)
    landing_error = throw.landing_error if thrown else NAN
    r_t = throw_performance(landing_error, reward_cfg) if thrown else 0.0
    speed = throw_decision.speed if (thrown and throw_decision) else NAN
    frame = {
        S.COLOR: np.asarray(color, np.uint8),
        S.DEPTH: np.asarray(height, np.float32).reshape(size, size, 1),
        S.LANDING_BEFORE: np.asarray(landing_before, np.uint8),
        S.LANDING_AFTER: np.asarray(landing_after, np.uint8),
        S.WRENCH: _vec(grasp.wrench if grasp else np.zeros(6), 6),
        S.WRENCH_TARE: _vec(grasp.wrench_tare if grasp else np.zeros(6), 6),
        S.MASS: _f32(grasp.mass if grasp else 0.0),
        S.TARGET: _vec(target, 3),
        # Single-channel images go to 16-bit PNG in LeRobot; they read back as their values.
        S.GRASP_MASK: (np.asarray(grasp.object_mask, np.uint16) if grasped
                       else np.zeros((size, size), np.uint16)).reshape(size, size, 1),
        # 64 x 6, flattened: LeRobot's aggregation cannot concatenate 2-D numeric columns.
        S.THROW_WRENCH: (np.asarray(throw.wrench_trace, np.float32).reshape(-1) if thrown
                         else np.full(64 * 6, np.nan, np.float32)),
        S.ACTION: _f32(decision.pixel[0], decision.pixel[1], decision.rotation, speed),
        S.REFERENCE_SPEED: _f32(throw_decision.reference_speed if (thrown and throw_decision) else NAN),
        S.COMPENSATION_SPEED: _f32(throw_decision.compensation_speed if (thrown and throw_decision) else NAN),
        S.LANDING_PIXEL: _vec(throw.landing.pixel if thrown else None, 2),
        S.LANDING_POSITION: _vec(throw.landing.position if thrown else None, 3),
        S.LANDING_DETECTED: np.array([bool(thrown and throw.landing.detected)]),
        S.GRASP_SUCCESS: np.array([grasped]),
        S.THROW_SUCCESS: np.array([bool(thrown and throw.success)]),
        S.REWARD: _f32(grasp_reward(grasped, r_t, reward_cfg)),
        S.DONE: np.array([bool(done)]),
        S.THROW_REWARD: _f32(r_t),
        S.LANDING_ERROR: _f32(landing_error),
        S.VALID: np.array([bool(valid)]),
        S.THROWN: np.array([thrown]),
        "complementary_info.overspeed": np.array([bool(thrown and throw.overspeed)]),
        "complementary_info.executed_speed": _f32(throw.executed_speed if thrown else NAN),
        "complementary_info.release_position": _vec(throw.release_position if thrown else None, 3),
        "complementary_info.release_distance": _f32(throw.release_distance if thrown else NAN),
        "complementary_info.release_height": _f32(throw.release_height if thrown else NAN),
        "complementary_info.release_angle": _f32(release_angle),
        "complementary_info.azimuth": _f32(throw.azimuth if thrown else NAN),
        "complementary_info.target_compartment": np.array([int(target_compartment)], np.int64),
        "complementary_info.grasp_position": _vec(grasp.position if grasp else None, 3),
        "complementary_info.grasp_angle": _f32(grasp.rotation_angle if grasp else
                                               math.pi * decision.rotation / 18),
        "task": task,
    }
    return frame


def sim_truth_features(*, grasp: GraspResult | None, throw: ThrowResult | None, objects,
                       object_ids: list[int], segmentation: np.ndarray | None, size: int) -> dict:
    """The simulator-only ground truth (sim.*), which a real robot's dataset leaves out."""
    grasped = grasp is not None and grasp.success
    held = grasp.truth.get("held_object", -1) if grasped else -1
    thrown = grasped and throw is not None
    obj = objects[held] if held >= 0 else None
    seg = np.zeros((size, size), np.uint16)
    if segmentation is not None:
        # session object index -> object id + 1 (0 stays the bin), a 16-bit PNG
        lookup = np.asarray([i + 1 for i in object_ids] + [0], np.uint16)
        seg = lookup[np.where(segmentation >= 0, segmentation, len(object_ids))]
    release = throw.truth.get("release", {}) if thrown else {}
    return {
        "sim.object_id": np.array([object_ids[held] if held >= 0 else -1], np.int64),
        "sim.true_mass": _f32(grasp.truth["true_mass"] if held >= 0 else NAN),
        "sim.k_linear": _f32(obj.aero.k_linear if obj else NAN),
        "sim.k_quadratic": _f32(obj.aero.k_quadratic if obj else NAN),
        "sim.k_fitted": _f32(fitted_linear_k(throw.truth, grasp.truth["true_mass"])
                             if (thrown and held >= 0) else NAN),
        "sim.com_offset": _vec(grasp.truth.get("grasp_offset_from_com") if held >= 0 else None, 3),
        "sim.release_velocity": _vec(release.get("velocity"), 3),
        "sim.first_contact": _vec(throw.truth.get("first_contact") if thrown else None, 3),
        "sim.rest_position": _vec(throw.truth.get("rest_position") if thrown else None, 3),
        "sim.rest_compartment": np.array([throw.truth.get("rest_compartment", -1) if thrown else -1],
                                         np.int64),
        "sim.segmentation": seg.reshape(size, size, 1),
    }
