"""The throw primitive t = (r, v, p0, alpha) and the watch on the object's flight.

`throw_geometry` places a throw toward a target (paper Eqs. 1-3). `ThrowPrimitive` moves the
held object to p0, swings it along the throw line and opens the fingers so that it leaves at
the release point r with speed ||v||, then heads back to the bin while `FlightWatch` follows
the object until it rests. `ThrowResult` carries what a real cell measures (the landing from
the box camera, the wrist wrench during the throw) and, under `truth`, the physics of the
release and the landing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cgtl_lr.physics import flight_time, held_release, release_speed
from cgtl_lr.sim import kinematics as kin
from cgtl_lr.sim import planning
from cgtl_lr.sim.actions import validate_speed
from cgtl_lr.sim.config import SceneConfig, ThrowConfig
from cgtl_lr.sim.contacts import GripContacts
from cgtl_lr.sim.dynamics import HOME_Q, CellDynamics
from cgtl_lr.sim.perception import (LandingDetection, TouchdownDetection, detect_landing,
                                    detect_touchdown, follow_to_rest, sight_objects)
from cgtl_lr.sim.sensing import BoxCameraBurst, CellViews, WristSensor
from cgtl_lr.sim.stopwatch import Stopwatch

WRENCH_TRACE_LENGTH = 64  # samples of the wrist wrench kept from each throw
P0_HOLD_TIME = 0.08  # s at p0 before the swing: the payload stops swinging
REST_SPEED = 0.02  # m/s: a landed object slower than this ...
REST_CHECK_EVERY = 25  # ... at this many steps' interval ...
REST_CHECKS = 3  # ... this many times in a row is at rest
TOUCHDOWN_LOOK_BEFORE = 0.10  # s before a drag-free throw's arrival the burst is looked at
CENTRE_FORWARD_MIN_OFFSET = 0.01  # m: a held centre nearer the tool point keeps the nearer wrist turn
# "beyond_reach" turns the centre forward where a drag-free throw with the nearer turn needs more
# than this share of the arm's fastest along the line: the drag the planner does not know adds
# to it (replayed at the true k, the box's own throws needed at most 0.73 of the fastest (95th
# percentile), those to the far position 0.85-1.2; README, "Holding the centre forward")
CENTRE_FORWARD_REACH = 0.85


def landing_search(t: ThrowConfig, touchdown: TouchdownDetection, follow) -> np.ndarray | None:
    """Where `detect_landing` looks for the thrown object: where `follow()` (the burst following
    it from its touch-down) last saw it; with no touch-down seen, nowhere (NaN: no landing) or,
    with `t.landing_fallback`, anywhere (None: the largest changed region). None too without
    `t.landing_follow` (the paper's detector)."""
    if not t.landing_follow:
        return None
    if touchdown.detected:
        return np.asarray(follow(), float)
    return None if t.landing_fallback else np.full(3, np.nan)


@dataclass
class ThrowResult:
    target: np.ndarray  # (3,) target landing position
    target_compartment: int
    requested_speed: float
    executed_speed: float
    overspeed: bool
    max_feasible_speed: float
    release_position: np.ndarray  # planned r
    release_height: float  # r_z - target_z (negative: target below the release point)
    release_distance: float  # horizontal distance from r to the target
    azimuth: float
    landing: LandingDetection  # where it came to rest (the success criterion's compartment)
    touchdown: TouchdownDetection  # where it first arrived at the box (the burst of frames)
    landing_before: np.ndarray  # box camera images
    landing_after: np.ndarray
    success: bool  # landed in the target compartment (from the detected landing position)
    landing_error: float  # m, horizontal distance detected landing -> target (Eq. 15)
    wrench_trace: np.ndarray  # (64, 6) wrist wrench during the throw
    truth: dict = field(default_factory=dict)


def throw_geometry(config: ThrowConfig, target) -> dict:
    """Where a throw toward `target` starts and releases (paper Eqs. 1-3).

    Returns p0, the azimuth alpha, the release point r, and the horizontal distance and
    relative height from r to the target: the inputs of the projectile equations.
    """
    t = config
    target = np.asarray(target, float)
    alpha = float(np.arctan2(target[1], target[0]))
    direction = np.array([np.cos(alpha), np.sin(alpha)])
    p0 = np.array([*(t.p0_radius * direction), t.p0_height])
    elev = np.deg2rad(t.elevation_deg)
    u = np.array([np.cos(elev) * direction[0], np.cos(elev) * direction[1], np.sin(elev)])
    release = p0 + t.release_distance * u
    distance = float(np.linalg.norm(target[:2] - release[:2]))
    return {"p0": p0, "azimuth": alpha, "release": release, "distance": distance,
            "height": float(target[2] - release[2]), "elevation": elev}


class ThrowPrimitive:
    def __init__(self, dynamics: CellDynamics, wrist: WristSensor, views: CellViews,
                 contacts: GripContacts, config: SceneConfig, stopwatch: Stopwatch):
        self.dynamics, self.wrist, self.views, self.contacts = dynamics, wrist, views, contacts
        self.config, self.stopwatch = config, stopwatch
        config.throw.check()
        self._planned = None  # (key, q_p0, path) of the last throw planned (_p0_and_path)
        # (3,) [m] the held object's centre minus the tool point, world frame, as the cell
        # measured it after the grasp's lift (GraspResult.held_offset); NaN: not known
        self.held_offset = np.full(3, np.nan)

    def __call__(self, target, speed, target_compartment: int = -1) -> ThrowResult:
        """Throw the held object toward `target` at release speed ||v|| = `speed` [m/s]."""
        speed = validate_speed(speed)
        cfg, dyn = self.config, self.dynamics
        cell, d, t = dyn.cell, dyn.data, cfg.throw
        target = np.asarray(target, float)
        geo = throw_geometry(t, target)
        with self.stopwatch("planning"):
            q_p0, path = self._p0_and_path(geo)
        dyn.run(planning.joint_move(dyn.arm_q_target, q_p0, dyn.dt, cfg.grasp.speed_scale))
        dyn.hold(q_p0, P0_HOLD_TIME)
        before_rgb, before_dist = self.views.landing_view()
        burst = BoxCameraBurst.for_scene(self.views)
        before_burst = burst.before()
        held = self.contacts.held_object(d)
        if held < 0:
            held = self.contacts.lifted_object(d, dyn.object_positions()[:, 2])
        if held >= 0:
            dyn.leave_bench(held)  # it is about to fly out past the bench's edge
        with self.stopwatch("planning"):
            plan = planning.plan_throw(
                q_p0, geo["p0"], geo["azimuth"], speed, elevation=geo["elevation"],
                release_distance=t.release_distance, acceleration_fraction=t.acceleration_fraction,
                follow_through=t.follow_through, max_speed=t.max_speed, dt=dyn.dt,
                tool_offset=cell.tcp_offset, release_lead_time=cfg.gripper.command_latency + t.release_lead,
                cruise_past=t.cruise_past_release, path=path,
            )
        trace: list[np.ndarray] = []
        release_state: dict = {}
        open_at = plan.trajectory.events["open_gripper"]
        peak = [0.0]
        dof = cell.arm_dof_adr
        on_gripper = self.contacts.gripper_query(held) if held >= 0 else None

        def during_throw(k: int) -> None:
            trace.append(self.wrist.read())
            peak[0] = max(peak[0], float(np.max(np.abs(d.qvel[dof]) / kin.JOINT_SPEED_LIMITS)))
            if k == open_at:
                dyn.command_gripper(1.0)
            if held < 0 or k < open_at:
                return
            touching = on_gripper.any(d)
            if not release_state and not touching:
                b = cell.object_body_ids[held]
                release_state.update(
                    time=k * dyn.dt, position=d.xipos[b].copy(), velocity=d.cvel[b, 3:].copy(),
                    tcp=d.site_xpos[cell.tcp_site].copy(), recontact=False)
            elif release_state and touching:
                release_state["recontact"] = True  # the fingers hit it again after the release

        dyn.run(plan.trajectory, on_step=during_throw)
        # Head back over the bin while the object is in the air.
        back = planning.joint_move(plan.trajectory.q[-1], HOME_Q, dyn.dt, cfg.grasp.speed_scale)
        landing_truth = FlightWatch(dyn, self.contacts, held, t.flight_timeout, burst).follow(back)
        after_rgb, after_dist = self.views.landing_view()
        # Where in the burst to start looking: a while before a drag-free throw would reach the
        # target (the burst starts when the throw motion ends, after the release).
        burst_start = (len(plan.trajectory) - open_at) * dyn.dt - cfg.gripper.command_latency
        arrival = float(flight_time(geo["distance"], max(plan.executed_speed, 1e-3), geo["elevation"], 1.0, 0.0))
        first_frame = int(max(0.0, arrival - TOUCHDOWN_LOOK_BEFORE - burst_start) / burst.frame_interval) \
            if np.isfinite(arrival) else 0
        resting = sight_objects(before_dist, after_dist, self.views.landing_camera())
        touchdown = detect_touchdown(burst.frame, len(burst), burst.frame_interval, before_burst,
                                     burst.camera(), first_frame=first_frame, resting=resting)
        # The landing: the image difference's region where the burst last saw the object after
        # its touch-down. When the burst never saw it come down: the largest changed region
        # (landing_fallback), or none. landing_follow false: the largest changed region in
        # colour alone, the paper's detector.
        near = landing_search(t, touchdown, lambda: follow_to_rest(
            burst.frame, len(burst), before_burst, burst.camera(), int(round(touchdown.time / burst.frame_interval)),
            touchdown.position).point)
        detection = detect_landing(before_rgb, after_rgb, after_dist, self.views.landing_camera(), near=near,
                                   before_distance=before_dist if t.landing_follow else None)
        if detection.detected:
            landed_compartment = cell.box.compartment_of(detection.position[:2])
            error = float(np.linalg.norm(detection.position[:2] - target[:2]))
        else:
            landed_compartment, error = -1, float("nan")
        success = bool(detection.detected and target_compartment >= 0
                       and landed_compartment == target_compartment)
        trace_arr = np.array(trace) if trace else np.zeros((1, 6))
        idx = np.linspace(0, len(trace_arr) - 1, WRENCH_TRACE_LENGTH).round().astype(int)
        truth = {
            "thrown_object": held,
            "object_name": cell.objects[held].name if held >= 0 else "",
            "release": release_state,
            "detected_compartment": landed_compartment,
            "peak_joint_speed_ratio": peak[0],  # measured max |qd| / limit during the throw
            **landing_truth,
        }
        dyn.command_gripper(1.0, immediate=True)
        if held >= 0:
            dyn.set_sleep(held, allowed=True)
        return ThrowResult(
            target=target, target_compartment=target_compartment, requested_speed=speed,
            executed_speed=plan.executed_speed, overspeed=plan.overspeed,
            max_feasible_speed=plan.max_feasible_speed, release_position=plan.release_position,
            release_height=geo["height"], release_distance=geo["distance"], azimuth=geo["azimuth"],
            landing=detection, touchdown=touchdown, landing_before=before_rgb, landing_after=after_rgb,
            success=success, landing_error=error, wrench_trace=trace_arr[idx], truth=truth,
        )

    def release_lever(self, target, offset) -> dict:
        """Where a point held at `offset` (3,) [m] from the tool point (world frame, now) leaves
        a throw toward `target` planned from the arm's pose now: `lever_offset`, its offset from
        the release point r, and `lever_velocity`, its velocity per unit release speed less the
        throw line's direction u, both in the throw frame (forward along the azimuth, left,
        up). So it leaves from r + lever_offset with velocity ||v|| (u + lever_velocity): the
        gripper turns on its way (the wrist's flick, `planning.throw_path`), and the turn moves
        and speeds up an off-centre grasp's object. NaN where the throw cannot be planned.
        The robot's own kinematics: a real cell's planner gives the same."""
        geo = throw_geometry(self.config.throw, np.asarray(target, float))
        offset = np.asarray(offset, float)
        if not np.isfinite(offset).all():
            return {"lever_offset": np.full(3, np.nan), "lever_velocity": np.full(3, np.nan)}
        try:
            _, path = self._p0_and_path(geo)
        except (planning.PlanningError, np.linalg.LinAlgError):
            return {"lever_offset": np.full(3, np.nan), "lever_velocity": np.full(3, np.nan)}
        return self._lever(geo, path, offset)

    def _lever(self, geo: dict, path, offset: np.ndarray) -> dict:
        """`release_lever` along a planned joint path (throw_path's (s, q, dq))."""
        cell, t = self.dynamics.cell, self.config.throw
        s, q_path, dq_path = path
        az = geo["azimuth"]
        hold = kin.tool_pose(self.dynamics.arm_q_target, cell.tcp_offset)[:3, :3]
        k = min(int(np.searchsorted(s, t.release_distance)), len(s) - 1)  # the release (as plan_throw's)
        pose, jac = kin.pose_and_jacobian(q_path[k], cell.tcp_offset)
        spin = (jac @ dq_path[k])[3:]  # rad/s per m/s of tool speed
        frame = np.column_stack([[np.cos(az), np.sin(az), 0.0], [-np.sin(az), np.cos(az), 0.0], [0.0, 0.0, 1.0]])
        at_release = pose[:3, :3] @ hold.T @ offset  # the body-fixed offset, turned with the gripper
        return {"lever_offset": frame.T @ at_release, "lever_velocity": frame.T @ np.cross(spin, at_release)}

    def _p0_and_path(self, geo: dict):
        """p0's joint configuration and the throw line's joint path from it (planning.throw_path)
        for a throw planned from the arm's configuration now; the last one is kept, so that
        the throw that follows a `release_lever` does not plan it again."""
        t = self.config.throw
        length = t.release_distance + t.cruise_past_release + t.follow_through
        key = (tuple(np.round(geo["release"], 9)), tuple(np.round(self.dynamics.arm_q_target, 12)), length,
               tuple(np.round(self.held_offset, 6)) if t.centre_forward != "never" else None)
        if self._planned is None or self._planned[0] != key:
            nearer, other = self._p0_turns(geo)
            q_p0, path = nearer[0], self._path(geo, nearer[0], length)
            if other[1] > nearer[1] and (t.centre_forward == "always" or not self._reaches(geo, q_p0, path)):
                try:
                    q_p0, path = other[0], self._path(geo, other[0], length)
                except (planning.PlanningError, np.linalg.LinAlgError):  # keep the nearer turn
                    q_p0 = nearer[0]
            self._planned = (key, q_p0, path)
        return self._planned[1], self._planned[2]

    def _path(self, geo: dict, q_p0: np.ndarray, length: float):
        elev, az = geo["elevation"], geo["azimuth"]
        u = np.array([np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)])
        return planning.throw_path(q_p0, geo["p0"], u, length, self.dynamics.cell.tcp_offset)

    def _reaches(self, geo: dict, q_p0: np.ndarray, path) -> bool:
        """Whether a drag-free throw of the held centre (its measured offset) along `path`
        reaches the target within `CENTRE_FORWARD_REACH` of the arm's fastest along it."""
        t, cell = self.config.throw, self.dynamics.cell
        lever = self._lever(geo, path, self.held_offset)
        d, h, a, f = held_release(geo["distance"], geo["height"], geo["elevation"],
                                  lever["lever_offset"], lever["lever_velocity"])
        fastest = planning.plan_throw(
            q_p0, geo["p0"], geo["azimuth"], 1.0, elevation=geo["elevation"], release_distance=t.release_distance,
            acceleration_fraction=t.acceleration_fraction, follow_through=t.follow_through, max_speed=t.max_speed,
            dt=self.dynamics.dt, tool_offset=cell.tcp_offset, cruise_past=t.cruise_past_release,
            path=path).max_feasible_speed
        need = float(release_speed(d, h, 1.0, 0.0, a)) / f
        return bool(np.isfinite(need) and need <= CENTRE_FORWARD_REACH * min(fastest, t.max_speed))

    def _p0_turns(self, geo: dict) -> list[tuple[np.ndarray, float]]:
        """The two joint configurations at p0 with the finger closing axis across the throw
        and the tool cocked back by the wind-up angle (it flicks forward through the throw, see
        plan_throw), the nearer in joint space first, each with how far it holds the measured
        centre of the object ahead of the tool point [m] (0 where that is not known or within
        `CENTRE_FORWARD_MIN_OFFSET`, or with `throw.centre_forward` "never")."""
        cell, t = self.dynamics.cell, self.config.throw
        seed = HOME_Q.copy()
        seed[0] = HOME_Q[0] + geo["azimuth"] - np.arctan2(cell.bin_center[1], cell.bin_center[0])
        current = self.dynamics.arm_q_target
        hold = kin.tool_pose(current, cell.tcp_offset)[:3, :3]
        forward = np.array([np.cos(geo["azimuth"]), np.sin(geo["azimuth"]), 0.0])
        offset = self.held_offset
        by_centre = (t.centre_forward != "never" and bool(np.isfinite(offset).all())
                     and float(np.linalg.norm(offset[:2])) >= CENTRE_FORWARD_MIN_OFFSET)
        wind_up = np.deg2rad(t.wind_up_deg)
        turns = []
        for sign in (1.0, -1.0):
            rot = planning.top_down_rotation(geo["azimuth"] + sign * np.pi / 2, wind_up,
                                             geo["azimuth"] + np.pi / 2)
            q = planning.solve_pose(planning.pose(rot, geo["p0"]), [seed], cell.tcp_offset)
            q = kin.nearest_equivalent(q, current)
            ahead = float(forward @ (kin.tool_pose(q, cell.tcp_offset)[:3, :3] @ hold.T @ offset)) if by_centre else 0.0
            turns.append((float(np.abs(q - current).max()), q, ahead))
        turns.sort(key=lambda turn: turn[0])
        return [(q, ahead) for _, q, ahead in turns]


class FlightWatch:
    """Follows thrown object `obj` (-1: none) to its first contact with anything but the
    gripper, then until it rests or `timeout` seconds pass since the release's end; the box
    camera's `burst` (if any) takes its frames meanwhile."""

    def __init__(self, dynamics: CellDynamics, contacts: GripContacts, obj: int, timeout: float,
                 burst: BoxCameraBurst | None = None):
        self.dynamics, self.timeout, self.obj, self.burst = dynamics, timeout, obj, burst
        self.steps = 0
        self.first: dict = {}  # first_contact, flight_time, com_at_first_contact
        self.still = 0  # rest checks in a row the object passed
        if obj >= 0:
            self.body = int(dynamics.cell.object_body_ids[obj])
            self._landed = contacts.apart_from_gripper_query(obj)

    def follow(self, arm_path: planning.JointTrajectory) -> dict:
        """Simulate until the object rests; its first contact and resting place.

        The arm does not wait for the landing: it follows `arm_path` (back toward the bin)
        while the object flies, as a real cell would, then holds.
        """
        dyn = self.dynamics
        if self.obj < 0:
            dyn.run(arm_path)
            return {"first_contact": np.full(3, np.nan), "rest_position": np.full(3, np.nan),
                    "rest_compartment": -1, "flight_time": float("nan"),
                    "com_at_first_contact": np.full(3, np.nan)}
        done = [False]

        burst = self.burst

        def on_step(_k: int) -> bool:
            if burst is not None:
                burst.after_step()
            done[0] = self._watch(1)
            return done[0]

        def every_step() -> None:  # the burst's frames while the rest checks step in chunks
            if burst.recording:
                burst.after_step()

        dyn.run(arm_path, on_step=on_step)
        q_end = arm_path.q[-1]
        remaining = self.timeout - self.steps * dyn.dt
        if not done[0] and not self.first and remaining > 0:  # still in the air: step by step
            dyn.hold(q_end, remaining, on_chunk=lambda n: on_step(0), chunk=1)
        remaining = int(round((self.timeout - self.steps * dyn.dt) / dyn.dt))
        if self.first and self.still < REST_CHECKS and remaining > 0:
            # Rest checks every REST_CHECK_EVERY steps; the burst's last frames are taken step by
            # step within whole chunks, so the physics is that of one hold.
            framed = 0
            if burst is not None and burst.recording:
                framed = min(remaining, -(-burst.steps_left // REST_CHECK_EVERY) * REST_CHECK_EVERY)
                dyn.hold(q_end, framed * dyn.dt, on_chunk=lambda n: self._watch(REST_CHECK_EVERY),
                         chunk=REST_CHECK_EVERY, on_step=every_step)
            if self.still < REST_CHECKS and remaining > framed:
                dyn.hold(q_end, (remaining - framed) * dyn.dt, chunk=REST_CHECK_EVERY,
                         on_chunk=lambda n: self._watch(REST_CHECK_EVERY))
        rest = dyn.data.xipos[self.body].copy()
        box = dyn.cell.box
        in_box = rest[2] < box.floor_height + self.dynamics.config.box.wall_height
        first = self.first
        return {
            "first_contact": first.get("first_contact", np.full(3, np.nan)),
            "flight_time": first.get("flight_time", float("nan")),
            "com_at_first_contact": first.get("com_at_first_contact", np.full(3, np.nan)),
            "rest_position": rest,
            "rest_compartment": box.compartment_of(rest[:2]) if in_box else -1,
        }

    def _touched_down(self) -> None:
        """Record the object's first contact with anything but the gripper, if it has one."""
        d = self.dynamics.data
        index = self._landed.indices(d)
        if index.size:
            c = index[0]
            self.first.update(first_contact=d.contact.pos[c].copy(),
                              flight_time=self.steps * self.dynamics.dt,
                              com_at_first_contact=d.xipos[self.body].copy())

    def _watch(self, n: int) -> bool:
        """After `n` more steps: once per step in flight, every REST_CHECK_EVERY steps after
        the touch-down. True once at rest (or out of time)."""
        dyn = self.dynamics
        self.steps += n
        if not self.first:
            self._touched_down()
            return self.steps * dyn.dt >= self.timeout
        if self.steps % REST_CHECK_EVERY < n or n >= REST_CHECK_EVERY:
            speed = np.linalg.norm(dyn.data.cvel[self.body, 3:])
            self.still = self.still + 1 if speed < REST_SPEED else 0
        return self.still >= REST_CHECKS or self.steps * dyn.dt >= self.timeout
