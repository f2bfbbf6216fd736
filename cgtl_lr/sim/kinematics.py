"""UR3 kinematics from Universal Robots' published standard-DH parameters.

Pure numpy, independent of MuJoCo, so it doubles as the reference the MJCF model is checked
against (tests/test_kinematics.py) and as the planner's fast forward/inverse kinematics.
Frames: the DH base frame is the robot's `base` site; frame 6 is the `flange` site.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

# Standard DH (UR convention; sources in models/ur3/README.md): a [m], d [m], alpha [rad].
DH_A = np.array([0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0])
DH_D = np.array([0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819])
DH_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])

# UR3 joint speed limits [rad/s]: 180 deg/s on the three big joints, 360 deg/s on the wrists.
JOINT_SPEED_LIMITS = np.deg2rad([180.0, 180.0, 180.0, 360.0, 360.0, 360.0])
JOINT_RANGE = np.deg2rad(360.0)  # +-360 deg on every joint


_COS_ALPHA = np.cos(DH_ALPHA)
_SIN_ALPHA = np.sin(DH_ALPHA)


def _dh_transform(theta: float, i: int) -> np.ndarray:
    """Rz(theta) Tz(d_i) Tx(a_i) Rx(alpha_i) of joint i as a 4x4 matrix."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = _COS_ALPHA[i], _SIN_ALPHA[i]
    out = np.empty((4, 4))
    out[0] = (ct, -st * ca, st * sa, DH_A[i] * ct)
    out[1] = (st, ct * ca, -ct * sa, DH_A[i] * st)
    out[2] = (0.0, sa, ca, DH_D[i])
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


def dh_frames(q: np.ndarray) -> list[np.ndarray]:
    """All DH frames 0..6 (4x4, in the base frame) for joint angles q (6,)."""
    frames = [np.eye(4)]
    for i in range(6):
        frames.append(frames[-1] @ _dh_transform(float(q[i]), i))
    return frames


def flange_pose(q: np.ndarray) -> np.ndarray:
    """DH frame 6 (the flange) in the base frame, as a 4x4 homogeneous transform."""
    return dh_frames(q)[-1]


def tool_pose(q: np.ndarray, tool_offset: np.ndarray) -> np.ndarray:
    """Pose of a tool point fixed in the flange frame at `tool_offset` (3,) [m]."""
    pose = flange_pose(q).copy()
    pose[:3, 3] = pose[:3, :3] @ np.asarray(tool_offset, dtype=float) + pose[:3, 3]
    return pose


def pose_and_jacobian(q: np.ndarray, tool_offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool pose (4x4) and its 6x6 Jacobian [linear; angular] in the base frame, one FK pass."""
    frames = dh_frames(q)
    pose = frames[-1].copy()
    pose[:3, 3] = pose[:3, :3] @ np.asarray(tool_offset, dtype=float) + pose[:3, 3]
    stacked = np.stack(frames[:6])
    z = stacked[:, :3, 2]
    r = pose[:3, 3] - stacked[:, :3, 3]
    jac = np.empty((6, 6))
    # z x r for the six joints at once (np.cross is slow on tiny arrays)
    jac[0] = z[:, 1] * r[:, 2] - z[:, 2] * r[:, 1]
    jac[1] = z[:, 2] * r[:, 0] - z[:, 0] * r[:, 2]
    jac[2] = z[:, 0] * r[:, 1] - z[:, 1] * r[:, 0]
    jac[3:] = z.T
    return pose, jac


def geometric_jacobian(q: np.ndarray, tool_offset: np.ndarray) -> np.ndarray:
    """6x6 Jacobian [linear; angular] of the tool point, base frame."""
    return pose_and_jacobian(q, tool_offset)[1]


def rotation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Axis-angle vector (3,) that rotates `current` onto `target` (both 3x3, base frame)."""
    r = target @ current.T
    cos = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-9:
        return 0.5 * axis
    if np.pi - angle < 1e-6:
        # Near 180 deg the antisymmetric part vanishes; take the axis from the symmetric part.
        w, v = np.linalg.eigh((r + r.T) / 2.0)
        return angle * v[:, np.argmax(w)]
    return angle * axis / (2.0 * np.sin(angle))


@dataclass
class IKResult:
    q: np.ndarray
    success: bool
    position_error: float  # [m]
    orientation_error: float  # [rad]
    iterations: int


def inverse_kinematics(
    target: np.ndarray,
    seed: np.ndarray,
    tool_offset: np.ndarray,
    *,
    max_iterations: int = 100,
    position_tolerance: float = 1e-5,
    orientation_tolerance: float = 1e-4,
    damping: float = 1e-3,
) -> IKResult:
    """Damped-least-squares IK for a full tool pose (4x4 target), starting from `seed`.

    The seed picks the arm configuration (shoulder/elbow/wrist branch): the solver stays on
    the branch it starts from, which is what a planner moving between nearby poses wants.
    """
    q = np.array(seed, dtype=float)
    target = np.asarray(target, dtype=float)
    err_p, err_r = np.inf, np.inf
    for it in range(1, max_iterations + 1):
        pose, jac = pose_and_jacobian(q, tool_offset)
        dp = target[:3, 3] - pose[:3, 3]
        dr = rotation_error(pose[:3, :3], target[:3, :3])
        err_p, err_r = float(np.linalg.norm(dp)), float(np.linalg.norm(dr))
        if err_p < position_tolerance and err_r < orientation_tolerance:
            return IKResult(q, True, err_p, err_r, it)
        e = np.concatenate([dp, dr])
        jjt = jac @ jac.T + damping**2 * np.eye(6)
        step = jac.T @ np.linalg.solve(jjt, e)
        # Limit the step so the linearisation stays valid far from the solution.
        norm = np.linalg.norm(step)
        if norm > 0.5:
            step *= 0.5 / norm
        q = q + step
    return IKResult(q, False, err_p, err_r, max_iterations)


def nearest_equivalent(q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The same joint angles shifted by multiples of 2*pi to lie nearest `reference`, staying
    inside the +-360 deg joint range (a shift changes no pose; a clip would)."""
    q = np.asarray(q, dtype=float)
    reference = np.asarray(reference, dtype=float)
    turns = np.arange(-3, 4)[:, None] * 2 * np.pi
    candidates = q[None, :] + turns  # (7, 6)
    inside = np.abs(candidates) <= JOINT_RANGE + 1e-9
    distance = np.where(inside, np.abs(candidates - reference[None, :]), np.inf)
    return candidates[np.argmin(distance, axis=0), np.arange(q.size)]
