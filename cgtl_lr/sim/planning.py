"""Joint trajectories for the UR3: point-to-point moves, straight tool lines, and the throw.

Everything here is kinematics on the DH model (cgtl_lr.sim.kinematics); the simulator's
actuators then track the sampled trajectories as a UR controller would. A trajectory never
commands more than the UR3's joint speeds: free moves are timed to stay under them and a
throw that would need more is slowed to what the arm can do and says so.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cgtl_lr.sim import kinematics as kin

# Joint accelerations used for free moves [rad/s^2] (UR3 controller defaults are of this order).
FREE_MOVE_ACCELERATION = np.array([16.0, 16.0, 16.0, 32.0, 32.0, 32.0])


class PlanningError(RuntimeError):
    """No joint trajectory reaches the requested tool pose."""


@dataclass
class JointTrajectory:
    """Joint positions and velocities sampled every `dt` seconds."""

    q: np.ndarray  # (N, 6)
    qd: np.ndarray  # (N, 6)
    dt: float
    events: dict[str, int] = field(default_factory=dict)  # name -> sample index

    @property
    def duration(self) -> float:
        return len(self.q) * self.dt

    def __len__(self) -> int:
        return len(self.q)

    def then(self, other: "JointTrajectory") -> "JointTrajectory":
        events = dict(self.events)
        events.update({k: v + len(self) for k, v in other.events.items()})
        return JointTrajectory(np.vstack([self.q, other.q]), np.vstack([self.qd, other.qd]),
                               self.dt, events)


def hold(q: np.ndarray, duration: float, dt: float) -> JointTrajectory:
    n = max(1, int(round(duration / dt)))
    return JointTrajectory(np.repeat(np.asarray(q, float)[None], n, 0), np.zeros((n, 6)), dt)


def _trapezoid(distance: float, v_max: float, a_max: float, dt: float):
    """Samples of a rest-to-rest trapezoidal profile s(t), s'(t) with s from 0 to distance."""
    if distance <= 0:
        return np.zeros(1), np.zeros(1)
    t_acc = v_max / a_max
    if a_max * t_acc**2 > distance:  # triangular: never reaches v_max
        t_acc = np.sqrt(distance / a_max)
        v_max = a_max * t_acc
    t_flat = (distance - a_max * t_acc**2) / v_max
    total = 2 * t_acc + t_flat
    t = np.arange(1, int(np.ceil(total / dt)) + 1) * dt
    t = np.minimum(t, total)
    s = np.where(
        t < t_acc, 0.5 * a_max * t**2,
        np.where(t < t_acc + t_flat, 0.5 * a_max * t_acc**2 + v_max * (t - t_acc),
                 distance - 0.5 * a_max * (total - t) ** 2),
    )
    sd = np.where(t < t_acc, a_max * t,
                  np.where(t < t_acc + t_flat, v_max, a_max * (total - t)))
    return s, np.maximum(sd, 0.0)


def joint_move(q_start, q_goal, dt: float, speed_scale: float = 0.6) -> JointTrajectory:
    """Straight line in joint space, synchronised so every joint starts and stops together."""
    q_start, q_goal = np.asarray(q_start, float), np.asarray(q_goal, float)
    delta = q_goal - q_start
    span = np.abs(delta)
    if span.max() < 1e-9:
        return hold(q_goal, dt, dt)
    moving = span > 1e-9
    v = np.min(kin.JOINT_SPEED_LIMITS[moving] * speed_scale / span[moving])
    a = np.min(FREE_MOVE_ACCELERATION[moving] / span[moving])
    s, sd = _trapezoid(1.0, v, a, dt)
    return JointTrajectory(q_start + s[:, None] * delta, sd[:, None] * delta, dt)


def tool_line(q_start, target_position, dt: float, tool_offset, speed: float = 0.25,
              acceleration: float = 1.5, waypoint_spacing: float = 0.02) -> JointTrajectory:
    """Straight tool-point line at constant orientation (descend and lift).

    IK is solved at waypoints `waypoint_spacing` apart and joint positions are interpolated
    between them; over 2 cm the tool strays from the line by a fraction of a millimetre.
    """
    q_start = np.asarray(q_start, float)
    start = kin.tool_pose(q_start, tool_offset)
    delta = np.asarray(target_position, float) - start[:3, 3]
    length = float(np.linalg.norm(delta))
    if length < 1e-9:
        return hold(q_start, dt, dt)
    direction = delta / length
    n_way = max(2, int(np.ceil(length / waypoint_spacing)) + 1)
    s_way = np.linspace(0.0, length, n_way)
    q_way = [q_start]
    for si in s_way[1:]:
        target = start.copy()
        target[:3, 3] = start[:3, 3] + si * direction
        res = kin.inverse_kinematics(target, q_way[-1], tool_offset, max_iterations=30)
        if not res.success:
            raise PlanningError(f"tool line: no IK solution at {target[:3, 3].round(3)} "
                                f"(position error {res.position_error * 1000:.1f} mm)")
        q_way.append(res.q)
    q_way = np.array(q_way)
    slopes = np.diff(q_way, axis=0) / np.diff(s_way)[:, None]  # dq/ds per segment
    s, sd = _trapezoid(length, speed, acceleration, dt)
    segment = np.clip(np.searchsorted(s_way, s, side="right") - 1, 0, n_way - 2)
    q = np.column_stack([np.interp(s, s_way, q_way[:, j]) for j in range(6)])
    return JointTrajectory(q, slopes[segment] * sd[:, None], dt)


def top_down_rotation(yaw: float, pitch: float = 0.0, pitch_axis_yaw: float = 0.0) -> np.ndarray:
    """Flange orientation with the tool z axis pointing down and the fingers closing along
    world direction `yaw`; then pitched by `pitch` about the horizontal axis at
    `pitch_axis_yaw`. Flange y is the finger closing axis (see ur3.xml)."""
    c, s = np.cos(yaw), np.sin(yaw)
    y_axis = np.array([c, s, 0.0])
    z_axis = np.array([0.0, 0.0, -1.0])
    x_axis = np.cross(y_axis, z_axis)
    rot = np.column_stack([x_axis, y_axis, z_axis])
    if pitch != 0.0:
        axis = np.array([np.cos(pitch_axis_yaw), np.sin(pitch_axis_yaw), 0.0])
        rot = _axis_rotation(axis, pitch) @ rot
    return rot


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def pose(rotation: np.ndarray, position) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = position
    return out


def solve_pose(target: np.ndarray, seeds, tool_offset) -> np.ndarray:
    """IK from several seeds; the first solution found (seeds in order of preference)."""
    best = None
    for seed in seeds:
        res = kin.inverse_kinematics(target, seed, tool_offset, max_iterations=200)
        if res.success:
            return kin.nearest_equivalent(res.q, np.asarray(seed, float))
        if best is None or res.position_error < best.position_error:
            best = res
    raise PlanningError(
        f"no IK solution for tool position {target[:3, 3].round(3)} "
        f"(best position error {best.position_error * 1000:.1f} mm)"
    )


@dataclass
class ThrowPlan:
    trajectory: JointTrajectory
    requested_speed: float
    executed_speed: float
    max_feasible_speed: float
    overspeed: bool  # the request exceeded the UR3's joint speeds and was slowed down
    release_index: int  # sample at which the TCP reaches the release point r
    release_position: np.ndarray  # r
    release_velocity: np.ndarray  # TCP velocity at r (executed)
    release_angular_velocity: np.ndarray
    p0: np.ndarray
    azimuth: float  # alpha
    peak_joint_speed_ratio: float  # max over joints and time of |qd| / limit


def throw_path(q_p0, p0, direction, length: float, tool_offset, step: float = 0.003):
    """Joint path q(s) and dq/ds for the tool point moving along `direction` from p0.

    Only the tool point's line is prescribed. The three remaining degrees of freedom go where
    the UR3 is fastest: dq/ds is the minimum-norm solution weighted by the joint speed limits,
    so the wrist joints (twice as fast) flick the gripper forward during the throw, as a
    human wrist does, and the gripper's orientation changes along the way.
    """
    n = int(np.ceil(length / step)) + 1
    s = np.linspace(0.0, length, n)
    ds = s[1] - s[0]
    weights = np.diag(kin.JOINT_SPEED_LIMITS**2)
    q = np.asarray(q_p0, float).copy()
    p0 = np.asarray(p0, float)
    qs, dqs = [], []
    for si in s:
        pose, jac6 = kin.pose_and_jacobian(q, tool_offset)
        jac = jac6[:3]
        jwj = jac @ weights @ jac.T
        if np.linalg.cond(jwj) > 1e8:
            raise PlanningError(f"throw path meets a singularity at s={si:.3f} m")
        dq = weights @ jac.T @ np.linalg.solve(jwj, direction)
        qs.append(q.copy())
        dqs.append(dq)
        # Step along the line with a correction that pulls the tool back onto it (no drift).
        error = p0 + (si + ds) * direction - (pose[:3, 3] + ds * direction)
        q = q + dq * ds + weights @ jac.T @ np.linalg.solve(jwj, error)
    q_path = np.array(qs)
    lowest = min(min(f[2, 3] for f in kin.dh_frames(qq)[2:]) for qq in q_path[:: max(1, n // 12)])
    if lowest < 0.02:
        raise PlanningError("throw path would drive the arm into the workbench")
    return s, q_path, np.array(dqs)


def plan_throw(q_p0, p0, azimuth: float, speed: float, *, elevation: float,
               release_distance: float, acceleration_fraction: float, follow_through: float,
               max_speed: float, dt: float, tool_offset,
               release_lead_time: float = 0.0, cruise_past: float = 0.0, path=None) -> ThrowPlan:
    """The paper's throw: constant Cartesian acceleration from rest at p0, constant speed to
    the release point r at distance c_d along the throw line and `cruise_past` metres beyond
    it, then braking over `follow_through` metres (Eqs. 1-3; the line rises at `elevation`
    toward azimuth alpha). The gripper's open event comes `release_lead_time` before r.

    Joint speeds scale with the tool speed along a fixed path, so the largest tool speed the
    arm can reach is computed exactly from dq/ds; a faster request is executed at that speed
    and flagged (`overspeed`), never run faster than the UR3 allows.
    """
    u = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                  np.sin(elevation)])
    s_acc = acceleration_fraction * release_distance
    s_brake = release_distance + cruise_past  # where the braking starts
    length = s_brake + follow_through
    # (`path`: throw_path's (s, q, dq) for these arguments, computed already)
    s, q_path, dq_path = path if path is not None else throw_path(q_p0, p0, u, length, tool_offset)
    # Speed profile shape (s-dot / v) along the path: sqrt ramp, cruise, braking.
    shape = np.where(s < s_acc, np.sqrt(np.clip(s / s_acc, 0, 1)),
                     np.where(s <= s_brake, 1.0,
                              np.sqrt(np.clip(1 - (s - s_brake) / follow_through, 0, 1))))
    ratio = np.abs(dq_path) / kin.JOINT_SPEED_LIMITS  # joint speed / limit per unit tool speed
    max_feasible = float(1.0 / np.max(ratio * shape[:, None]))
    requested = float(speed)
    executed = min(requested, max_feasible, max_speed)
    overspeed = requested > max_feasible + 1e-9

    a = executed**2 / (2 * s_acc)
    t_acc = executed / a
    t_cruise = (s_brake - s_acc) / executed
    b = executed**2 / (2 * follow_through)
    t_brake = executed / b
    total = t_acc + t_cruise + t_brake
    t = np.arange(1, int(np.ceil(total / dt)) + 1) * dt
    t = np.minimum(t, total)
    st = np.where(t < t_acc, 0.5 * a * t**2,
                  np.where(t < t_acc + t_cruise, s_acc + executed * (t - t_acc),
                           length - 0.5 * b * (total - t) ** 2))
    sdt = np.where(t < t_acc, a * t,
                   np.where(t < t_acc + t_cruise, executed, b * (total - t)))
    st = np.clip(st, 0, length)
    q = np.column_stack([np.interp(st, s, q_path[:, j]) for j in range(6)])
    dq = np.column_stack([np.interp(st, s, dq_path[:, j]) for j in range(6)])
    qd = dq * sdt[:, None]
    t_release = t_acc + (release_distance - s_acc) / executed
    release_index = min(int(np.searchsorted(t, t_release - 1e-12)), len(t) - 1)
    events = {"release": release_index,
              "open_gripper": max(0, release_index - int(round(release_lead_time / dt)))}
    k_rel = int(np.searchsorted(s, release_distance))
    k_rel = min(k_rel, len(s) - 1)
    jac = kin.geometric_jacobian(q_path[k_rel], tool_offset)
    twist = jac @ dq_path[k_rel] * executed
    return ThrowPlan(
        trajectory=JointTrajectory(q, qd, dt, events), requested_speed=requested,
        executed_speed=executed, max_feasible_speed=max_feasible, overspeed=overspeed,
        release_index=release_index,
        release_position=np.asarray(p0, float) + release_distance * u,
        release_velocity=twist[:3], release_angular_velocity=twist[3:],
        p0=np.asarray(p0, float), azimuth=azimuth,
        peak_joint_speed_ratio=float(np.max(np.abs(qd) / kin.JOINT_SPEED_LIMITS)),
    )
