"""An `Attempt` as one dataset frame and back, feature by feature (datasets/specs/*.yaml).

`attempt_to_frame` is what the recorders write; `frame_to_attempt` reads a recorded frame (a
dict of feature -> value, as `cgtl_lr.datasets.loading` or the journal give it) back into the
same record, so learners and tools handle recorded and live attempts alike.
"""

from __future__ import annotations

import math

import numpy as np

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.rewards import RewardConfig, grasp_reward, throw_performance
from cgtl_lr.rollout.attempt import (Attempt, GraspDecision, GraspOutcome, SimTruth, ThrowDecision,
                                     ThrowOutcome)

NAN = float("nan")
WRENCH_TRACE_SHAPE = (64, 6)  # the throw's wrist wrench trace, stored flattened


def _f32(*values) -> np.ndarray:
    return np.asarray(values, dtype=np.float32).reshape(-1)


def _vec(value, n: int) -> np.ndarray:
    if value is None:
        return np.full(n, np.nan, np.float32)
    return np.asarray(value, dtype=np.float32).reshape(n)


def _flag(value: bool) -> np.ndarray:
    return np.array([bool(value)])


def attempt_to_frame(a: Attempt, *, reward: RewardConfig, task: str, include_truth: bool = True) -> dict:
    """The frame of one attempt: the robot-side features (what a real cell records too) and,
    with `include_truth`, the simulator's `sim.*` ground truth."""
    size = a.depth.shape[0]
    g, t, throw = a.grasp_outcome, a.throw_outcome, a.throw
    grasped, thrown = a.valid and a.grasp_success, a.thrown
    r_t = throw_performance(t.landing_error, reward) if thrown else 0.0
    frame = {
        S.COLOR: np.asarray(a.color, np.uint8),
        S.DEPTH: np.asarray(a.depth, np.float32).reshape(size, size, 1),
        S.LANDING_BEFORE: np.asarray(a.landing_before, np.uint8),
        S.LANDING_AFTER: np.asarray(a.landing_after, np.uint8),
        S.WRENCH: _vec(g.wrench, 6),
        S.WRENCH_TARE: _vec(g.wrench_tare, 6),
        S.MASS: _f32(g.mass),
        S.TARGET: _vec(a.target, 3),
        # Single-channel images go to 16-bit PNG in LeRobot; they read back as their values.
        S.GRASP_MASK: (np.asarray(g.mask, np.uint16) if grasped
                       else np.zeros((size, size), np.uint16)).reshape(size, size, 1),
        # 64 x 6, flattened: LeRobot's aggregation cannot concatenate 2-D numeric columns.
        S.THROW_WRENCH: (np.asarray(t.wrench_trace, np.float32).reshape(-1) if thrown
                         else np.full(math.prod(WRENCH_TRACE_SHAPE), np.nan, np.float32)),
        S.ACTION: _f32(a.grasp.pixel[0], a.grasp.pixel[1], a.grasp.rotation, throw.speed if thrown else NAN),
        S.REFERENCE_SPEED: _f32(throw.reference_speed if thrown else NAN),
        S.COMPENSATION_SPEED: _f32(throw.compensation_speed if thrown else NAN),
        S.LANDING_PIXEL: _vec(t.landing_pixel if thrown else None, 2),
        S.LANDING_POSITION: _vec(t.landing_position if thrown else None, 3),
        S.LANDING_DETECTED: _flag(thrown and t.landing_detected),
        S.TOUCHDOWN_POSITION: _vec(t.touchdown_position if thrown else None, 3),
        S.TOUCHDOWN_DETECTED: _flag(thrown and t.touchdown_detected),
        S.GRASP_SUCCESS: _flag(grasped),
        S.THROW_SUCCESS: _flag(thrown and t.success),
        S.REWARD: _f32(grasp_reward(grasped, r_t, reward)),
        S.DONE: _flag(a.done),
        S.THROW_REWARD: _f32(r_t),
        S.LANDING_ERROR: _f32(t.landing_error if thrown else NAN),
        S.VALID: _flag(a.valid),
        S.THROWN: _flag(thrown),
        S.OVERSPEED: _flag(thrown and t.overspeed),
        S.EXECUTED_SPEED: _f32(t.executed_speed if thrown else NAN),
        S.RELEASE_POSITION: _vec(t.release_position if thrown else None, 3),
        S.RELEASE_DISTANCE: _f32(t.release_distance if thrown else NAN),
        S.RELEASE_HEIGHT: _f32(t.release_height if thrown else NAN),
        S.RELEASE_ANGLE: _f32(a.release_angle),
        S.AZIMUTH: _f32(t.azimuth if thrown else NAN),
        S.TARGET_COMPARTMENT: np.array([int(a.target_compartment)], np.int64),
        S.GRASP_POSITION: _vec(g.position, 3),
        S.GRASP_ANGLE: _f32(g.angle),
        S.RANGE_ERROR: _f32(t.range_error if thrown else NAN),
        S.LATERAL_ERROR: _f32(t.lateral_error if thrown else NAN),
        S.HINDSIGHT_SPEED: _f32(t.hindsight_speed if thrown else NAN),
        S.LEVER_OFFSET: _vec(t.lever_offset if thrown else None, 3),
        S.LEVER_VELOCITY: _vec(t.lever_velocity if thrown else None, 3),
        "task": task,
    }
    if include_truth:
        frame.update(_truth_features(a.truth or SimTruth(), size))
    return frame


def _truth_features(truth: SimTruth, size: int) -> dict:
    seg = truth.segmentation if truth.segmentation is not None else np.zeros((size, size), np.uint16)
    return {
        "sim.object_id": np.array([truth.object_id], np.int64),
        "sim.true_mass": _f32(truth.true_mass),
        "sim.k_linear": _f32(truth.k_linear),
        "sim.k_quadratic": _f32(truth.k_quadratic),
        "sim.k_fitted": _f32(truth.k_fitted),
        "sim.com_offset": _vec(truth.com_offset, 3),
        "sim.release_velocity": _vec(truth.release_velocity, 3),
        "sim.first_contact": _vec(truth.first_contact, 3),
        "sim.com_at_first_contact": _vec(truth.com_at_first_contact, 3),
        "sim.rest_position": _vec(truth.rest_position, 3),
        "sim.rest_compartment": np.array([truth.rest_compartment], np.int64),
        "sim.segmentation": np.asarray(seg, np.uint16).reshape(size, size, 1),
    }


# ----------------------------------------------------------------------------- and back
def _scalar(frame: dict, key: str, default=NAN):
    value = frame.get(key)
    return default if value is None else np.asarray(value).reshape(-1)[0].item()


def _array(frame: dict, key: str, n: int) -> np.ndarray:
    value = frame.get(key)
    return np.full(n, np.nan) if value is None else np.asarray(value, float).reshape(n)


def _image(frame: dict, key: str):
    value = frame.get(key)
    if value is None:
        return None
    value = np.asarray(value)
    return value[..., 0] if value.ndim == 3 and value.shape[-1] == 1 else value


def frame_to_attempt(frame: dict) -> Attempt:
    """A recorded frame (feature key -> value; images decoded) as an `Attempt`.

    Features a dataset lacks (a real robot's has no `sim.*`; a loader may skip images) come
    back as NaN / None. The detected landing's compartment is not a feature: -1 (unknown).
    """
    action = np.asarray(frame[S.ACTION], float).reshape(4)
    thrown = bool(_scalar(frame, S.THROWN))
    depth = _image(frame, S.DEPTH)
    mask = _image(frame, S.GRASP_MASK)
    grasp = GraspOutcome(
        success=bool(_scalar(frame, S.GRASP_SUCCESS)), mass=float(_scalar(frame, S.MASS)),
        wrench=_array(frame, S.WRENCH, 6), wrench_tare=_array(frame, S.WRENCH_TARE, 6),
        mask=None if mask is None else np.asarray(mask, np.uint8),
        position=_array(frame, S.GRASP_POSITION, 3), angle=float(_scalar(frame, S.GRASP_ANGLE)))
    throw = outcome = None
    if thrown:
        throw = ThrowDecision(float(action[3]), float(_scalar(frame, S.REFERENCE_SPEED)),
                              float(_scalar(frame, S.COMPENSATION_SPEED)))
        trace = frame.get(S.THROW_WRENCH)
        outcome = ThrowOutcome(
            executed_speed=float(_scalar(frame, S.EXECUTED_SPEED)),
            overspeed=bool(_scalar(frame, S.OVERSPEED, False)),
            landing_detected=bool(_scalar(frame, S.LANDING_DETECTED)),
            landing_pixel=_array(frame, S.LANDING_PIXEL, 2),
            landing_position=_array(frame, S.LANDING_POSITION, 3),
            success=bool(_scalar(frame, S.THROW_SUCCESS)),
            landing_error=float(_scalar(frame, S.LANDING_ERROR)), landing_compartment=-1,
            release_position=_array(frame, S.RELEASE_POSITION, 3),
            release_distance=float(_scalar(frame, S.RELEASE_DISTANCE)),
            release_height=float(_scalar(frame, S.RELEASE_HEIGHT)),
            azimuth=float(_scalar(frame, S.AZIMUTH)),
            wrench_trace=(np.full(WRENCH_TRACE_SHAPE, np.nan) if trace is None
                          else np.asarray(trace, float).reshape(WRENCH_TRACE_SHAPE)),
            touchdown_detected=bool(_scalar(frame, S.TOUCHDOWN_DETECTED, False)),
            touchdown_position=_array(frame, S.TOUCHDOWN_POSITION, 3),
            range_error=float(_scalar(frame, S.RANGE_ERROR)),
            lateral_error=float(_scalar(frame, S.LATERAL_ERROR)),
            hindsight_speed=float(_scalar(frame, S.HINDSIGHT_SPEED)),
            lever_offset=_array(frame, S.LEVER_OFFSET, 3), lever_velocity=_array(frame, S.LEVER_VELOCITY, 3))
    truth = None
    if "sim.object_id" in frame:
        truth = SimTruth(
            object_id=int(_scalar(frame, "sim.object_id")), true_mass=float(_scalar(frame, "sim.true_mass")),
            k_linear=float(_scalar(frame, "sim.k_linear")), k_quadratic=float(_scalar(frame, "sim.k_quadratic")),
            k_fitted=float(_scalar(frame, "sim.k_fitted")), com_offset=_array(frame, "sim.com_offset", 3),
            release_velocity=_array(frame, "sim.release_velocity", 3),
            first_contact=_array(frame, "sim.first_contact", 3),
            com_at_first_contact=_array(frame, "sim.com_at_first_contact", 3),
            rest_position=_array(frame, "sim.rest_position", 3),
            rest_compartment=int(_scalar(frame, "sim.rest_compartment", -1)),
            segmentation=_image(frame, "sim.segmentation"))
    return Attempt(
        color=frame.get(S.COLOR), depth=None if depth is None else np.asarray(depth, np.float32),
        target=_array(frame, S.TARGET, 3),
        target_compartment=int(_scalar(frame, S.TARGET_COMPARTMENT, -1)),
        release_angle=float(_scalar(frame, S.RELEASE_ANGLE)),
        grasp=GraspDecision((int(action[0]), int(action[1])), int(action[2])), grasp_outcome=grasp,
        throw=throw, throw_outcome=outcome, valid=bool(_scalar(frame, S.VALID, True)),
        done=bool(_scalar(frame, S.DONE)), landing_before=frame.get(S.LANDING_BEFORE),
        landing_after=frame.get(S.LANDING_AFTER), truth=truth)
