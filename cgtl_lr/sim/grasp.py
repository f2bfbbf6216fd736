"""The grasp primitive g = (u, phi): approach, descend, close, lift, weigh.

`GraspPrimitive` grasps top-down at heightmap pixel (u, v) with the fingers closing along
rotation phi, and judges the outcome as a real cell would: the fingers stopped on something
and the wrist weighs a payload. `GraspResult` carries those measurements and, under `truth`,
what only the simulator knows (which object is held, its true mass, the segmentation).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from cgtl_lr.sim import kinematics as kin
from cgtl_lr.sim import planning
from cgtl_lr.sim.actions import InvalidAction, rotation_angle, validate_grasp_action
from cgtl_lr.sim.cameras import Heightmap
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.contacts import GripContacts
from cgtl_lr.sim.dynamics import HOME_Q, CellDynamics
from cgtl_lr.sim.perception import grasp_mask, mass_from_wrench, payload_offset
from cgtl_lr.sim.sensing import CellViews, WristSensor
from cgtl_lr.sim.stopwatch import Stopwatch

TIP_BELOW_TCP = 0.010  # m: the fingertips sit 10 mm below the TCP (ur3.xml)
SURFACE_RADIUS = 0.008  # m: the local surface is the highest point within this of the pixel
FINGERS_STOPPED_SPEED = 0.002  # m/s per finger: the fingers are closed on the object (or shut)


@dataclass
class GraspResult:
    success: bool  # judged as a real robot would: fingers did not close on nothing
    pixel: tuple[int, int]
    rotation_index: int
    rotation_angle: float  # rad, finger closing axis in the world xy plane
    position: np.ndarray  # (3,) TCP position at the grasp
    finger_width: float  # m between the pads after the lift
    heightmap_before: Heightmap
    heightmap_after: Heightmap
    object_mask: np.ndarray  # (H, W) uint8 from the heightmap difference
    wrench_tare: np.ndarray  # (6,) before the grasp, arm at rest
    wrench: np.ndarray  # (6,) after the lift, arm at rest
    mass: float  # kg, paper Eq. 7
    truth: dict = field(default_factory=dict)
    # (3,) [m] the held object's centre estimated from what the cell measured, minus the TCP:
    # horizontally from the wrist's static torque after the lift (perception.payload_offset),
    # its height from the grasp mask (held_offset); NaN when nothing was grasped
    held_offset: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))


def held_offset(mask: np.ndarray, height: np.ndarray, geometry, tcp: np.ndarray, angle: float,
                band: float) -> np.ndarray:
    """Estimated centre of a grasped object minus the TCP [m] (3,), from the grasp mask (the
    heightmap difference), the heightmap before the grasp and the executed grasp (TCP position,
    closing angle): the centroid of the mask's pixels between the fingers (within `band` [m]
    of the TCP along the closing axis: the open fingers' span), at half the object's height,
    moved onto the line between the fingers (they centre what they close on). Zeros for an
    empty mask. The grasp uses its height; the wrench gives the horizontal offset better
    (the mask merges a touching neighbour that dropped too)."""
    rows, cols = np.nonzero(mask)
    closing = np.array([np.cos(angle), np.sin(angle)])
    xy = geometry.pixel_to_world(cols, rows) - tcp[:2]
    between = np.abs(xy @ closing) <= band / 2  # a neighbour beside the fingers is not held
    if not between.any():
        return np.zeros(3)
    offset = np.array([*xy[between].mean(axis=0), 0.5 * float(height[rows[between], cols[between]].max())
                       - float(tcp[2])])
    offset[:2] -= (offset[:2] @ closing) * closing
    return offset


class GraspPrimitive:
    def __init__(self, dynamics: CellDynamics, wrist: WristSensor, views: CellViews,
                 contacts: GripContacts, config: SceneConfig, stopwatch: Stopwatch):
        self.dynamics, self.wrist, self.views, self.contacts = dynamics, wrist, views, contacts
        self.config, self.stopwatch = config, stopwatch
        self._sensor = mujoco.mj_name2id(dynamics.model, mujoco.mjtObj.mjOBJ_SITE, "ft_site")

    def __call__(self, pixel, rotation_index) -> GraspResult:
        """Top-down grasp at heightmap pixel `pixel` = (u, v), fingers closing at rotation
        `rotation_index`; raises InvalidAction (before anything moves) for a bad action."""
        u, v, r = validate_grasp_action(self.config, pixel, rotation_index)
        cfg, dyn, g = self.config, self.dynamics, self.config.grasp
        cell, dt = dyn.cell, dyn.dt
        before = self.views.observe(with_segmentation=True)
        geometry = self.views.renderer.heightmap_geometry
        xy = geometry.pixel_to_world(u, v)
        rad = max(1, int(round(SURFACE_RADIUS / geometry.resolution)))
        patch = before.height[max(0, v - rad):v + rad + 1, max(0, u - rad):u + rad + 1]
        surface = float(patch.max())
        # Reach below the top by at least depth_below_surface and by 60 % of a tall object's
        # height, so the pads close below the widest part of a ball or a standing cup.
        depth = max(g.depth_below_surface, g.depth_fraction * surface)
        tcp_z = max(surface - depth, g.min_tip_clearance) + TIP_BELOW_TCP
        with self.stopwatch("planning"):
            q_pre, angle = self._approach(xy, tcp_z + g.approach_height, rotation_angle(cfg, r))
        dyn.command_gripper(1.0, immediate=True)
        z_before = dyn.object_positions()[:, 2]
        dyn.run(planning.joint_move(dyn.arm_q_target, q_pre, dt, g.speed_scale))
        tare = self.wrist.measure(settle=0.05)
        with self.stopwatch("planning"):
            down = planning.tool_line(q_pre, [*xy, tcp_z], dt, cell.tcp_offset, speed=g.line_speed,
                                      acceleration=g.line_acceleration)
        dyn.run(down)
        dyn.command_gripper(-1.0, immediate=True)
        self._squeeze(down.q[-1])
        pinched = self.contacts.held_object(dyn.data)
        if pinched >= 0:
            dyn.set_sleep(pinched, allowed=False)
        with self.stopwatch("planning"):
            up = planning.tool_line(down.q[-1], [*xy, g.lift_height], dt, cell.tcp_offset,
                                    speed=g.line_speed, acceleration=g.line_acceleration)
        dyn.run(up)
        loaded = self.wrist.measure(settle=0.12)
        width = dyn.finger_width()
        mass = mass_from_wrench(tare, loaded)
        # As a real cell judges it: the fingers stopped on something, and it was lifted.
        success = (width > cfg.gripper.success_min_width
                   and cfg.gripper.success_min_mass < mass < cfg.gripper.success_max_mass)
        held = self._held(pinched, z_before, success)
        # As on a real cell the heightmap after the grasp is taken with the arm, and what it
        # holds, out of the camera's view: the held object is left out of this render.
        after = self.views.observe_without(held if success else -1)
        mask = grasp_mask(before.height, after.height, (u, v))
        truth = {
            "held_object": held,
            "object_name": cell.objects[held].name if held >= 0 else "",
            "true_mass": float(cell.model.body_mass[cell.object_body_ids[held]]) if held >= 0 else 0.0,
            "segmentation_before": before.segmentation,
            "grasp_offset_from_com": self._offset_from_com(held) if held >= 0 else np.full(3, np.nan),
        }
        if not success:
            dyn.command_gripper(1.0, immediate=True)  # nothing held: open again
            if pinched >= 0:
                dyn.set_sleep(pinched, allowed=True)
        offset = np.full(3, np.nan)
        if success:  # the centre's height from the mask, its horizontal offset from the wrench
            offset = held_offset(mask, before.height, geometry, np.array([*xy, tcp_z]), angle,
                                 cfg.gripper.open_width)
            weighed = payload_offset(tare, loaded, self.dynamics.data.site_xmat[self._sensor].reshape(3, 3))
            if np.isfinite(weighed).all():
                offset[:2] = weighed
        return GraspResult(success, (u, v), r, angle, np.array([*xy, tcp_z]), width, before,
                           after, mask, tare, loaded, mass, truth, offset)

    def _approach(self, xy, z: float, angle: float) -> tuple[np.ndarray, float]:
        """Joint configuration above the grasp, on the home branch, with the shorter wrist
        turn; and the closing angle it reaches (angle or angle + pi: the gripper is symmetric)."""
        arm_q = self.dynamics.arm_q
        rot = planning.top_down_rotation(angle)
        try:
            q_pre = planning.solve_pose(planning.pose(rot, [*xy, z]), [HOME_Q, arm_q],
                                        self.dynamics.cell.tcp_offset)  # stay on the home branch
            q_pre = kin.nearest_equivalent(q_pre, arm_q)
            alt = q_pre.copy()
            alt[5] += np.pi if q_pre[5] - arm_q[5] < 0 else -np.pi
            if abs(alt[5] - arm_q[5]) < abs(q_pre[5] - arm_q[5]) and abs(alt[5]) <= kin.JOINT_RANGE:
                q_pre = alt
                angle = angle + np.pi
        except planning.PlanningError as exc:
            raise InvalidAction(f"grasp pixel: {exc}") from exc
        return q_pre, angle

    def _squeeze(self, q) -> None:
        """Close at `q` until the fingers stop (object caught or fully closed), then a little longer."""
        dyn = self.dynamics
        model = dyn.model
        dof = [int(model.jnt_dofadr[model.jnt_qposadr.tolist().index(a)])
               for a in dyn.cell.finger_qpos_adr]
        slow_chunks = [0]

        def stopped(done: int) -> bool:
            slow = np.abs(dyn.data.qvel[dof]).max() < FINGERS_STOPPED_SPEED
            slow_chunks[0] = slow_chunks[0] + 1 if slow else 0
            return done * dyn.dt > 0.06 and slow_chunks[0] >= 4
        dyn.hold(q, self.config.grasp.close_time, on_chunk=stopped)
        dyn.hold(q, 0.03)

    def _held(self, pinched: int, z_before: np.ndarray, success: bool) -> int:
        """Ground truth after the lift: the object between the pads; after a successful
        grasp, failing that, the object the wrist weighed."""
        data = self.dynamics.data
        held = self.contacts.held_object(data)
        if not success or held >= 0:
            return held
        held = self.contacts.lifted_object(data, self.dynamics.object_positions()[:, 2])
        if held < 0:
            held = pinched  # weighed, then lost before this check: still the grasped object
        if held < 0:  # held without touching both pads: the object that rose most
            rise = self.dynamics.object_positions()[:, 2] - z_before
            held = int(np.argmax(rise)) if rise.max() > 0.03 else -1
        return held

    def _offset_from_com(self, obj: int) -> np.ndarray:
        """TCP minus the held object's centre of mass, in the world frame [m]."""
        data, cell = self.dynamics.data, self.dynamics.cell
        return data.site_xpos[cell.tcp_site] - data.xipos[cell.object_body_ids[obj]]
