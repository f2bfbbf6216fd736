"""The simulated grasp-and-throw cell: bin sessions, grasp and throw primitives, sensing.

`GraspThrowSimulator` is what the Gymnasium environment, the recorders and the evaluation
drive. One `reset` drops a cluttered bin; each attempt is `grasp(u, v, rotation)` then, if it
held something, `throw(target, speed)`. Motions are joint trajectories tracked by the UR3's
actuators; the object is held by finger friction alone and released by opening the fingers.
Results carry what a real cell measures (heightmaps, wrench, mass, landing pixel) and, kept
apart under `truth`, what only a simulator knows.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from cgtl_lr.sim import kinematics as kin
from cgtl_lr.sim import planning
from cgtl_lr.sim.cameras import CellRenderer, Heightmap
from cgtl_lr.sim.cell import Cell, build_cell
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.objects import ObjectSpec, load_object_set
from cgtl_lr.sim.perception import (
    LandingDetection, PinholeCamera, detect_landing, grasp_mask, mass_from_wrench,
)

GRAVITY = 9.81
# Joint configuration above the bin: elbow up, wrist down (the branch all grasps stay on).
HOME_Q = np.array([2.758, -1.654, 1.698, -1.614, -1.571, 2.758])
WRENCH_TRACE_LENGTH = 64  # samples of the wrist wrench kept from each throw
# Nothing in this cell moves this fast unless the physics diverged: m/s and rad/s.
UNSTABLE_LINEAR_SPEED = 20.0
UNSTABLE_ANGULAR_SPEED = 500.0
DRAG_MIN_SPEED = 0.02  # m/s; slower objects get no drag force (see _apply_drag)


class SimulationUnstable(RuntimeError):
    """The physics diverged (NaN or exploding velocities); the attempt is invalid."""


class InvalidAction(ValueError):
    """An action outside its declared range; the message names the field."""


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
    landing: LandingDetection
    landing_before: np.ndarray  # box camera images
    landing_after: np.ndarray
    success: bool  # landed in the target compartment (from the detected landing position)
    landing_error: float  # m, horizontal distance detected landing -> target (Eq. 15)
    wrench_trace: np.ndarray  # (64, 6) wrist wrench during the throw
    truth: dict = field(default_factory=dict)


class GraspThrowSimulator:
    def __init__(self, config: SceneConfig | None = None, objects: list[ObjectSpec] | None = None):
        self.config = config or SceneConfig()
        self.object_pool = objects if objects is not None else load_object_set(self.config.objects)
        self.cell: Cell | None = None
        self.data: mujoco.MjData | None = None
        self.renderer: CellRenderer | None = None
        self.rng = np.random.default_rng(0)
        self._gripper_queue: list[tuple[int, float]] = []
        self._step_count = 0
        self.in_bin = np.zeros(0, dtype=bool)
        self.timing = {"physics": 0.0, "render": 0.0, "planning": 0.0}
        self._video: list[np.ndarray] | None = None
        self._observed: tuple[int, Heightmap] | None = None
        self._video_every = 1
        self._video_size = (640, 480)

    # ----------------------------------------------------------------- scene
    def reset(self, seed: int | None = None, objects: list[ObjectSpec] | None = None) -> None:
        """New bin session: draw objects, drop them into the bin, let them settle."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        cfg = self.config
        if objects is None:
            n = cfg.num_objects
            if n < 1:
                raise ValueError(f"scene.num_objects: expected an integer >= 1, got {n}")
            replace = n > len(self.object_pool)
            idx = self.rng.choice(len(self.object_pool), size=n, replace=replace)
            objects = [self.object_pool[i] for i in idx]
        if self.renderer is not None:
            self.renderer.close()
        self.cell = build_cell(cfg, objects, self.rng)
        self.data = mujoco.MjData(self.cell.model)
        self.renderer = CellRenderer(self.cell)
        self._k_linear = np.array([o.aero.k_linear for o in objects]) if cfg.drag.enabled else np.zeros(len(objects))
        self._k_quadratic = np.array([o.aero.k_quadratic for o in objects]) if cfg.drag.enabled else np.zeros(len(objects))
        self._gripper_queue = []
        self._step_count = 0
        self._observed = None
        d = self.data
        d.qpos[self.cell.arm_qpos_adr] = HOME_Q
        d.ctrl[self.cell.position_actuators] = HOME_Q
        d.ctrl[self.cell.gripper_actuator] = 1.0  # open
        d.qpos[self.cell.finger_qpos_adr] = cfg.gripper.open_width / 2
        mujoco.mj_forward(self.cell.model, d)
        self._bind_state_views()
        self._hold(HOME_Q, cfg.settle_time)
        self._settle_objects()
        self._update_bench_contacts()
        self.in_bin = self._objects_in_bin()

    @property
    def dt(self) -> float:
        return self.cell.model.opt.timestep if self.cell else self.config.timestep

    @property
    def arm_q(self) -> np.ndarray:
        return self.data.qpos[self.cell.arm_qpos_adr].copy()

    def _settle_objects(self, max_time: float = 3.0) -> None:
        """Keep simulating until the dropped objects are still (or max_time passes)."""
        steps = int(0.1 / self.dt)
        for _ in range(int(max_time / 0.1)):
            speeds = self._object_speeds()
            if speeds.size == 0 or speeds.max() < 0.01:
                break
            self._hold(self.arm_q_target, steps * self.dt)

    def _object_speeds(self) -> np.ndarray:
        cell, d = self.cell, self.data
        return np.linalg.norm(d.cvel[cell.object_body_ids, 3:], axis=1)

    def object_positions(self) -> np.ndarray:
        return self.data.xipos[self.cell.object_body_ids].copy()  # centres of mass

    def _objects_in_bin(self) -> np.ndarray:
        cell = self.cell
        p = self.object_positions()
        inside = np.all(np.abs(p[:, :2] - cell.bin_center) < cell.bin_half, axis=1)
        return inside & (p[:, 2] > -0.01) & (p[:, 2] < self.config.bin.wall_height + 0.05)

    # Contact bits of scene.xml: objects on the bench meet the bench's top plane, others its box.
    _ON_BENCH_AFFINITY, _OFF_BENCH_AFFINITY = 1 | 2 | 4 | 8, 1 | 2 | 4 | 16

    def _set_sleep(self, obj: int, allowed: bool) -> None:
        """An object in the hand must never fall asleep: MuJoCo would keep waking it against
        the (never sleeping) arm, and every wake-up jolts the contact forces the wrist weighs."""
        model = self.cell.model
        tree = model.body_treeid[self.cell.object_body_ids[obj]]
        model.tree_sleep_policy[tree] = (mujoco.mjtSleepPolicy.mjSLEEP_AUTO_ALLOWED if allowed
                                         else mujoco.mjtSleepPolicy.mjSLEEP_NEVER)

    def _leave_bench(self, obj: int) -> None:
        """Object `obj` may now be below the bench top: collide with the bench as a box."""
        start, end = self.cell.object_geom_ranges[obj]
        self.cell.model.geom_conaffinity[start:end] = self._OFF_BENCH_AFFINITY

    def _update_bench_contacts(self) -> None:
        """Objects that left the bench's footprint (or sank below its top) use its box."""
        model = self.cell.model
        bench = model.geom("workbench")
        centre, half = model.geom_pos[bench.id][:2], model.geom_size[bench.id][:2]
        p = self.object_positions()
        off = np.any(np.abs(p[:, :2] - centre) > half, axis=1) | (p[:, 2] < -0.005)
        for i in np.nonzero(off)[0]:
            self._leave_bench(int(i))

    @property
    def bin_empty(self) -> bool:
        return not bool(self._objects_in_bin().any())

    # --------------------------------------------------------------- physics
    def _bind_state_views(self) -> None:
        """Numpy views into MjData for the hot loop (the ids are contiguous by construction)."""
        cell, d = self.cell, self.data
        pos, vel = cell.position_actuators, cell.velocity_actuators
        assert np.all(np.diff(pos) == 1) and np.all(np.diff(vel) == 1)
        self._ctrl_pos = d.ctrl[pos[0]:pos[-1] + 1]
        self._ctrl_vel = d.ctrl[vel[0]:vel[-1] + 1]
        ids = cell.object_body_ids
        if len(ids) and np.all(np.diff(ids) == 1):
            self._object_cvel = d.cvel[ids[0]:ids[-1] + 1, 3:]
            self._object_force = d.xfrc_applied[ids[0]:ids[-1] + 1, :3]
        else:
            self._object_cvel = self._object_force = None

    def _apply_drag(self) -> None:
        """Air drag on every moving object: F = -(k_lin + k_quad |v|) v at its centre of mass.

        cvel is each (single-body) tree's spatial velocity at its centre of mass, from the
        last step's forward pass: the force lags one step (2 ms), nothing at these speeds.
        Below 2 cm/s the drag is under a millinewton and is left at exactly zero, so objects
        at rest in the bin can fall asleep (MuJoCo skips sleeping bodies; any applied force
        would keep them awake).
        """
        if self._object_cvel is None:
            return
        v = self._object_cvel
        speed = np.sqrt(np.einsum("ij,ij->i", v, v))[:, None]
        coefficient = np.where(speed > DRAG_MIN_SPEED,
                               self._k_linear[:, None] + self._k_quadratic[:, None] * speed, 0.0)
        np.multiply(-coefficient, v, out=self._object_force)
        self._object_force += 0.0  # -0.0 -> +0.0: MuJoCo counts any non-zero bit pattern as a force

    def _command_gripper(self, value: float, immediate: bool = False) -> None:
        """Queue an open (+1) / close (-1) command; it acts after the modelled latency."""
        delay = 0 if immediate else int(round(self.config.gripper.command_latency / self.dt))
        self._gripper_queue.append((self._step_count + delay, value))

    def _apply_gripper_commands(self) -> None:
        while self._gripper_queue and self._gripper_queue[0][0] <= self._step_count:
            self.data.ctrl[self.cell.gripper_actuator] = self._gripper_queue.pop(0)[1]

    def _check_stable(self) -> None:
        d = self.data
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            raise SimulationUnstable("simulation state became NaN/Inf")
        lin = np.abs(d.cvel[:, 3:]).max()
        ang = np.abs(d.cvel[:, :3]).max()
        if lin > UNSTABLE_LINEAR_SPEED or ang > UNSTABLE_ANGULAR_SPEED:
            raise SimulationUnstable(f"velocities exploded ({lin:.1f} m/s, {ang:.1f} rad/s)")
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            raise SimulationUnstable("MuJoCo reported a bad acceleration (diverging physics)")

    def _capture_video(self, steps_done: int) -> None:
        if self._video is not None and self._step_count // self._video_every != (
                self._step_count - steps_done) // self._video_every:
            self._video.append(self.renderer.side_view(self.data, *self._video_size))

    def _run(self, traj: planning.JointTrajectory, on_step=None) -> None:
        """Track a joint trajectory sample by sample (servo set-points, never teleporting).

        `on_step(k)` runs after each physics step; returning True ends the run early.
        """
        model, d = self.cell.model, self.data
        ctrl_pos, ctrl_vel = self._ctrl_pos, self._ctrl_vel
        q, qd = traj.q, traj.qd
        start = time.perf_counter()
        for k in range(len(traj)):
            if self._gripper_queue:
                self._apply_gripper_commands()
            ctrl_pos[:] = q[k]
            ctrl_vel[:] = qd[k]
            self._apply_drag()
            mujoco.mj_step(model, d)
            self._step_count += 1
            if self._step_count % 25 == 0:
                self._check_stable()
            if self._video is not None:
                self._capture_video(1)
            if on_step is not None and on_step(k):
                break
        self._check_stable()
        self.timing["physics"] += time.perf_counter() - start

    def _hold(self, q, duration: float, on_chunk=None, chunk: int = 5) -> None:
        """Hold the arm at `q` for `duration` seconds, stepping physics `chunk` steps at a time.

        The set-point does not change, so MuJoCo steps in batches; the drag force is refreshed
        every chunk (10 ms), short against the objects' drag time constants (m/k > 0.5 s).
        `on_chunk(steps_done)` returning True ends the hold early.
        """
        model, d = self.cell.model, self.data
        self._ctrl_pos[:] = q
        self._ctrl_vel[:] = 0.0
        total = max(1, int(round(duration / self.dt)))
        done = 0
        start = time.perf_counter()
        while done < total:
            n = min(chunk, total - done)
            self._apply_gripper_commands()
            self._apply_drag()
            mujoco.mj_step(model, d, nstep=n)
            self._step_count += n
            done += n
            self._check_stable()
            if self._video is not None:
                self._capture_video(n)
            if on_chunk is not None and on_chunk(done):
                break
        self.timing["physics"] += time.perf_counter() - start

    # --------------------------------------------------------------- sensing
    def _wrench_sample(self) -> np.ndarray:
        """The load on the sensor in its frame (z along the tool), without noise or bias.

        MuJoCo reports the force the parent exerts on the child; the load the tool puts on
        the sensor is its opposite, so a payload hanging below a downward tool reads +Fz.
        """
        cell, d = self.cell, self.data
        f = d.sensordata[cell.ft_force_adr:cell.ft_force_adr + 3]
        t = d.sensordata[cell.ft_torque_adr:cell.ft_torque_adr + 3]
        return -np.concatenate([f, t])

    def _sensor_reading(self, wrench: np.ndarray) -> np.ndarray:
        s = self.config.sensor
        noise = np.concatenate([self.rng.normal(0, s.force_noise_std, 3),
                                self.rng.normal(0, s.torque_noise_std, 3)])
        return wrench + np.concatenate([s.force_bias, s.torque_bias]) + noise

    def measure_wrench(self, settle: float = 0.15, max_wait: float = 1.0) -> np.ndarray:
        """Average of `samples` noisy readings once the reading has stopped changing.

        As on a real cell, wait `settle` seconds, then until a payload swinging in the grip
        has calmed down (Fz steady to 10 mN, 1 g, over 80 ms), at most `max_wait` seconds.
        """
        q = self.arm_q_target
        self._hold(q, settle)
        window = max(2, int(0.08 / self.dt))
        recent: list[float] = []

        def steady(_done: int) -> bool:
            recent.append(float(self._wrench_sample()[2]))
            return len(recent) >= window and np.ptp(recent[-window:]) < 0.01

        self._hold(q, max_wait, on_chunk=steady, chunk=1)
        readings: list[np.ndarray] = []
        self._hold(q, self.config.sensor.samples * self.dt, chunk=1,
                   on_chunk=lambda _done: readings.append(self._sensor_reading(self._wrench_sample())))
        return np.mean(readings, axis=0)

    @property
    def arm_q_target(self) -> np.ndarray:
        return self.data.ctrl[self.cell.position_actuators].copy()

    def observe(self, with_segmentation: bool = False) -> Heightmap:
        """The bin's RGB-D heightmap now. Nothing moves between two calls at the same
        simulation step, so the second call returns the first one's images."""
        cached = self._observed
        if cached is not None and cached[0] == self._step_count:
            hm = cached[1]
            if with_segmentation and hm.segmentation is None:
                start = time.perf_counter()
                hm.segmentation = self.renderer.heightmap_segmentation(self.data)
                self.timing["render"] += time.perf_counter() - start
            return hm
        start = time.perf_counter()
        hm = self.renderer.heightmap(self.data, self.rng, with_segmentation=with_segmentation)
        self.timing["render"] += time.perf_counter() - start
        self._observed = (self._step_count, hm)
        return hm

    def _observe_without(self, obj: int) -> Heightmap:
        if obj < 0:
            return self.observe()
        model = self.cell.model
        start, end = self.cell.object_geom_ranges[obj]
        groups = model.geom_group[start:end].copy()
        model.geom_group[start:end] = 5  # a group no camera of the cell renders
        try:
            t0 = time.perf_counter()
            hm = self.renderer.heightmap(self.data, self.rng)
            self.timing["render"] += time.perf_counter() - t0
        finally:
            model.geom_group[start:end] = groups
        return hm

    def landing_camera(self) -> PinholeCamera:
        cell = self.cell
        size = self.config.camera.landing_size
        return PinholeCamera(cell.model.cam_pos[cell.landing_camera].copy(),
                             self.config.camera.landing_fovy_deg, size, size)

    def _landing_view(self, with_depth: bool = True):
        start = time.perf_counter()
        out = self.renderer.landing_view(self.data, with_depth)
        self.timing["render"] += time.perf_counter() - start
        return out

    def side_view(self, width: int = 640, height: int = 480) -> np.ndarray:
        return self.renderer.side_view(self.data, width, height)

    def start_video(self, fps: float = 30.0, width: int = 640, height: int = 480) -> None:
        """Collect side-view frames at `fps` of simulated time until `stop_video()`."""
        self._video = []
        self._video_every = max(1, int(round(1.0 / (fps * self.dt))))
        self._video_size = (width, height)

    def stop_video(self) -> list[np.ndarray]:
        frames, self._video = self._video or [], None
        return frames

    # ---------------------------------------------------------------- grasp
    def validate_grasp_action(self, pixel, rotation_index) -> tuple[int, int, int]:
        size = self.config.camera.heightmap_size
        rotations = self.config.grasp.rotations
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

    def rotation_angle(self, index: int) -> float:
        return np.pi * index / self.config.grasp.rotations

    def _held_object(self) -> int:
        """Ground truth: the object touching both finger pads (-1 when none)."""
        d, cell, model = self.data, self.cell, self.cell.model
        left = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "left_pad")
        right = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "right_pad")
        touching = {left: set(), right: set()}
        body_to_obj = {int(b): i for i, b in enumerate(cell.object_body_ids)}
        finger_bodies = {int(model.geom_bodyid[left]): left, int(model.geom_bodyid[right]): right}
        for c in range(d.ncon):
            g1, g2 = int(d.contact.geom1[c]), int(d.contact.geom2[c])
            for a, b in ((g1, g2), (g2, g1)):
                fb = int(model.geom_bodyid[a])
                ob = int(model.geom_bodyid[b])
                if fb in finger_bodies and ob in body_to_obj:
                    touching[finger_bodies[fb]].add(body_to_obj[ob])
        both = touching[left] & touching[right]
        return min(both) if both else -1

    def _lifted_object(self) -> int:
        """Ground truth fallback: the object carried up with the gripper (touching any of its
        bodies, highest above the bin), when no object touches both pads."""
        d, model = self.data, self.cell.model
        gripper = self._gripper_bodies
        body_to_obj = {int(b): i for i, b in enumerate(self.cell.object_body_ids)}
        touching = set()
        for c in range(d.ncon):
            b1 = int(model.geom_bodyid[d.contact.geom1[c]])
            b2 = int(model.geom_bodyid[d.contact.geom2[c]])
            for a, b in ((b1, b2), (b2, b1)):
                if a in gripper and b in body_to_obj:
                    touching.add(body_to_obj[b])
        if not touching:
            return -1
        z = self.object_positions()[:, 2]
        return max(touching, key=lambda i: z[i])

    def _touches_gripper(self, obj: int) -> bool:
        """Ground truth: any contact between object `obj` and the gripper (pads, fingers, palm)."""
        d, model = self.data, self.cell.model
        body = int(self.cell.object_body_ids[obj])
        gripper = self._gripper_bodies
        for c in range(d.ncon):
            b1 = int(model.geom_bodyid[d.contact.geom1[c]])
            b2 = int(model.geom_bodyid[d.contact.geom2[c]])
            if (b1 == body and b2 in gripper) or (b2 == body and b1 in gripper):
                return True
        return False

    @property
    def _gripper_bodies(self) -> set[int]:
        model = self.cell.model
        return {int(model.body(n).id) for n in ("gripper_base", "left_finger", "right_finger")}

    def finger_width(self) -> float:
        return float(self.data.qpos[self.cell.finger_qpos_adr].sum())

    def grasp(self, pixel, rotation_index) -> GraspResult:
        """Top-down grasp g = (u, phi): approach, descend, close, lift, weigh."""
        u, v, r = self.validate_grasp_action(pixel, rotation_index)
        cfg, cell = self.config, self.cell
        g = cfg.grasp
        before = self.observe(with_segmentation=True)
        xy = self.renderer.heightmap_geometry.pixel_to_world(u, v)
        # Local surface: highest point within a finger's half-width of the pixel.
        rad = max(1, int(round(0.008 / self.renderer.heightmap_geometry.resolution)))
        patch = before.height[max(0, v - rad):v + rad + 1, max(0, u - rad):u + rad + 1]
        surface = float(patch.max())
        tip_below_tcp = 0.010  # fingertips sit 10 mm below the TCP (ur3.xml)
        # Reach below the top by at least depth_below_surface and by 60 % of a tall object's
        # height, so the pads close below the widest part of a ball or a standing cup.
        depth = max(g.depth_below_surface, g.depth_fraction * surface)
        tcp_z = max(surface - depth, g.min_tip_clearance) + tip_below_tcp
        angle = self.rotation_angle(r)
        rot = planning.top_down_rotation(angle)
        offset = cell.tcp_offset
        start = time.perf_counter()
        try:
            q_pre = planning.solve_pose(planning.pose(rot, [*xy, tcp_z + g.approach_height]),
                                        [HOME_Q, self.arm_q], offset)  # stay on the home branch
            q_pre = kin.nearest_equivalent(q_pre, self.arm_q)
            # The wrist may spin either way for a symmetric gripper: take the shorter turn.
            alt = q_pre.copy()
            alt[5] += np.pi if q_pre[5] - self.arm_q[5] < 0 else -np.pi
            if abs(alt[5] - self.arm_q[5]) < abs(q_pre[5] - self.arm_q[5]) and abs(alt[5]) <= kin.JOINT_RANGE:
                q_pre = alt
                angle = angle + np.pi
        except planning.PlanningError as exc:
            raise InvalidAction(f"grasp pixel: {exc}") from exc
        self.timing["planning"] += time.perf_counter() - start
        self._command_gripper(1.0, immediate=True)
        z_before = self.object_positions()[:, 2]
        self._run(planning.joint_move(self.arm_q_target, q_pre, self.dt, g.speed_scale))
        tare = self.measure_wrench(settle=0.05)
        start = time.perf_counter()
        down = planning.tool_line(q_pre, [*xy, tcp_z], self.dt, offset, speed=g.line_speed,
                                  acceleration=g.line_acceleration)
        self.timing["planning"] += time.perf_counter() - start
        self._run(down)
        self._command_gripper(-1.0, immediate=True)
        # Squeeze until the fingers stop (object caught or fully closed), then a little longer.
        fingers = self.cell.finger_qpos_adr
        dof = [int(self.cell.model.jnt_dofadr[self.cell.model.jnt_qposadr.tolist().index(a)])
               for a in fingers]
        moving = [0]

        def stopped(done: int) -> bool:
            slow = np.abs(self.data.qvel[dof]).max() < 0.002
            moving[0] = moving[0] + 1 if slow else 0
            return done * self.dt > 0.06 and moving[0] >= 4
        self._hold(down.q[-1], g.close_time, on_chunk=stopped)
        self._hold(down.q[-1], 0.03)
        pinched = self._held_object()
        if pinched >= 0:
            self._set_sleep(pinched, allowed=False)
        start = time.perf_counter()
        up = planning.tool_line(down.q[-1], [*xy, g.lift_height], self.dt, offset,
                                speed=g.line_speed, acceleration=g.line_acceleration)
        self.timing["planning"] += time.perf_counter() - start
        self._run(up)
        loaded = self.measure_wrench(settle=0.12)
        width = self.finger_width()
        mass = mass_from_wrench(tare, loaded)
        # As a real cell judges it: the fingers stopped on something, and it was lifted.
        success = (width > cfg.gripper.success_min_width
                   and cfg.gripper.success_min_mass < mass < cfg.gripper.success_max_mass)
        held = self._held_object()
        if success and held < 0:
            held = self._lifted_object()
        if success and held < 0:
            held = pinched  # weighed, then lost before this check: still the grasped object
        if success and held < 0:  # held without touching both pads: the object that rose most
            rise = self.object_positions()[:, 2] - z_before
            held = int(np.argmax(rise)) if rise.max() > 0.03 else -1
        # As on a real cell the heightmap after the grasp is taken with the arm, and what it
        # holds, out of the camera's view: the held object is left out of this render.
        after = self._observe_without(held if success else -1)
        mask = grasp_mask(before.height, after.height, (u, v))
        truth = {
            "held_object": held,
            "object_name": cell.objects[held].name if held >= 0 else "",
            "true_mass": float(cell.model.body_mass[cell.object_body_ids[held]]) if held >= 0 else 0.0,
            "segmentation_before": before.segmentation,
            "grasp_offset_from_com": self._grasp_offset(held) if held >= 0 else np.full(3, np.nan),
        }
        if not success:
            self._command_gripper(1.0, immediate=True)  # nothing held: open again
            if pinched >= 0:
                self._set_sleep(pinched, allowed=True)
        self._update_bench_contacts()
        self.in_bin = self._objects_in_bin()
        return GraspResult(success, (u, v), r, angle, np.array([*xy, tcp_z]), width, before,
                           after, mask, tare, loaded, mass, truth)

    def _grasp_offset(self, obj: int) -> np.ndarray:
        """TCP minus the held object's centre of mass, in the world frame [m]."""
        tcp = self.data.site_xpos[self.cell.tcp_site]
        return tcp - self.data.xipos[self.cell.object_body_ids[obj]]

    # ---------------------------------------------------------------- throw
    def throw_geometry(self, target) -> dict:
        """Where a throw toward `target` starts and releases (paper Eqs. 1-3).

        Returns p0, the azimuth alpha, the release point r, and the horizontal distance and
        relative height from r to the target: the inputs of the projectile equations.
        """
        t = self.config.throw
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

    def compartment_target(self, index: int) -> np.ndarray:
        return self.cell.box.compartment_center(index)

    def ideal_speed(self, target) -> float:
        """Release speed from the ideal projectile (no drag) for `target`."""
        geo = self.throw_geometry(target)
        d, h, a = geo["distance"], geo["height"], geo["elevation"]
        drop = d * math.tan(a) - h
        if drop <= 0:
            return float("nan")
        return d / math.cos(a) * math.sqrt(GRAVITY / (2 * drop))

    def _p0_configuration(self, geo: dict) -> np.ndarray:
        """Joint configuration at p0: finger closing axis across the throw, the tool cocked
        back by the wind-up angle (it flicks forward through the throw, see plan_throw)."""
        offset = self.cell.tcp_offset
        seed = HOME_Q.copy()
        seed[0] = HOME_Q[0] + geo["azimuth"] - np.arctan2(self.cell.bin_center[1], self.cell.bin_center[0])
        current = self.arm_q_target
        best = None
        wind_up = np.deg2rad(self.config.throw.wind_up_deg)
        for sign in (1.0, -1.0):
            rot = planning.top_down_rotation(geo["azimuth"] + sign * np.pi / 2, wind_up,
                                             geo["azimuth"] + np.pi / 2)
            q = planning.solve_pose(planning.pose(rot, geo["p0"]), [seed], offset)
            q = kin.nearest_equivalent(q, current)
            cost = float(np.abs(q - current).max())
            if best is None or cost < best[0]:
                best = (cost, q)
        return best[1]

    def validate_speed(self, speed) -> float:
        try:
            value = float(speed)
        except (TypeError, ValueError):
            raise InvalidAction(f"release speed: expected a number in m/s, got {speed!r}") from None
        if not math.isfinite(value) or value <= 0:
            raise InvalidAction(f"release speed: expected a finite speed > 0 m/s, got {speed!r}")
        return value

    def throw(self, target, speed, target_compartment: int = -1) -> ThrowResult:
        """Throw the held object toward `target` at release speed ||v|| = `speed` [m/s]."""
        speed = self.validate_speed(speed)
        cfg, cell, d = self.config, self.cell, self.data
        t = cfg.throw
        target = np.asarray(target, float)
        geo = self.throw_geometry(target)
        start = time.perf_counter()
        q_p0 = self._p0_configuration(geo)
        self.timing["planning"] += time.perf_counter() - start
        self._run(planning.joint_move(self.arm_q_target, q_p0, self.dt, cfg.grasp.speed_scale))
        self._hold(q_p0, 0.08)
        before_rgb = self._landing_view(with_depth=False)
        held = self._held_object()
        if held < 0:
            held = self._lifted_object()
        if held >= 0:
            self._leave_bench(held)  # it is about to fly out past the bench's edge
        start = time.perf_counter()
        plan = planning.plan_throw(
            q_p0, geo["p0"], geo["azimuth"], speed, elevation=geo["elevation"],
            release_distance=t.release_distance, acceleration_fraction=t.acceleration_fraction,
            follow_through=t.follow_through, max_speed=t.max_speed, dt=self.dt,
            tool_offset=cell.tcp_offset, release_lead_time=cfg.gripper.command_latency,
        )
        self.timing["planning"] += time.perf_counter() - start
        trace: list[np.ndarray] = []
        release_state: dict = {}
        open_at = plan.trajectory.events["open_gripper"]
        peak = [0.0]
        dof = cell.arm_dof_adr

        def during_throw(k: int) -> None:
            trace.append(self._sensor_reading(self._wrench_sample()))
            peak[0] = max(peak[0], float(np.max(np.abs(d.qvel[dof]) / kin.JOINT_SPEED_LIMITS)))
            if k == open_at:
                self._command_gripper(1.0)
            if held < 0 or k < open_at:
                return
            touching = self._touches_gripper(held)
            if not release_state and not touching:
                b = cell.object_body_ids[held]
                release_state.update(
                    time=k * self.dt, position=d.xipos[b].copy(), velocity=d.cvel[b, 3:].copy(),
                    tcp=d.site_xpos[cell.tcp_site].copy(), recontact=False)
            elif release_state and touching:
                release_state["recontact"] = True  # the fingers hit it again after the release

        self._run(plan.trajectory, on_step=during_throw)
        # Head back over the bin while the object is in the air.
        back = planning.joint_move(plan.trajectory.q[-1], HOME_Q, self.dt, cfg.grasp.speed_scale)
        landing_truth = self._fly_and_land(held, back)
        after_rgb, after_dist = self._landing_view()
        detection = detect_landing(before_rgb, after_rgb, after_dist, self.landing_camera())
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
        self._command_gripper(1.0, immediate=True)
        if held >= 0:
            self._set_sleep(held, allowed=True)
        self._update_bench_contacts()
        self.in_bin = self._objects_in_bin()
        return ThrowResult(
            target=target, target_compartment=target_compartment, requested_speed=speed,
            executed_speed=plan.executed_speed, overspeed=plan.overspeed,
            max_feasible_speed=plan.max_feasible_speed, release_position=plan.release_position,
            release_height=geo["height"], release_distance=geo["distance"], azimuth=geo["azimuth"],
            landing=detection, landing_before=before_rgb, landing_after=after_rgb,
            success=success, landing_error=error, wrench_trace=trace_arr[idx], truth=truth,
        )

    def _fly_and_land(self, obj: int, arm_path: planning.JointTrajectory) -> dict:
        """Simulate until the thrown object rests; record its first contact and resting place.

        The arm does not wait for the landing: it follows `arm_path` (back toward the bin)
        while the object flies, as a real cell would, then holds.
        """
        cell, d, model = self.cell, self.data, self.cell.model
        timeout = self.config.throw.flight_timeout
        if obj < 0:
            self._run(arm_path)
            return {"first_contact": np.full(3, np.nan), "rest_position": np.full(3, np.nan),
                    "rest_compartment": -1, "flight_time": float("nan"),
                    "com_at_first_contact": np.full(3, np.nan)}
        body = int(cell.object_body_ids[obj])
        gripper_bodies = self._gripper_bodies
        first: dict = {}
        still = [0]
        steps = [0]

        def touched_down() -> bool:
            for c in range(d.ncon):
                b1 = int(model.geom_bodyid[d.contact.geom1[c]])
                b2 = int(model.geom_bodyid[d.contact.geom2[c]])
                if body in (b1, b2) and not ({b1, b2} & gripper_bodies):
                    first.update(first_contact=d.contact.pos[c].copy(),
                                 flight_time=steps[0] * self.dt,
                                 com_at_first_contact=d.xipos[body].copy())
                    return True
            return False

        def watch(n: int = 1) -> bool:
            """Once per step in flight; every 25 steps after touch-down: True once at rest."""
            steps[0] += n
            if not first:
                touched_down()
                return steps[0] * self.dt >= timeout
            if steps[0] % 25 < n or n >= 25:
                still[0] = still[0] + 1 if np.linalg.norm(d.cvel[body, 3:]) < 0.02 else 0
            return still[0] >= 3 or steps[0] * self.dt >= timeout

        done = [False]

        def on_step(_k: int) -> bool:
            done[0] = watch(1)
            return done[0]

        self._run(arm_path, on_step=on_step)
        q_end = arm_path.q[-1]
        remaining = timeout - steps[0] * self.dt
        if not done[0] and not first and remaining > 0:  # still in the air: step by step
            self._hold(q_end, remaining, on_chunk=lambda n: watch(1), chunk=1)
        remaining = timeout - steps[0] * self.dt
        if first and still[0] < 3 and remaining > 0:
            self._hold(q_end, remaining, on_chunk=lambda n: watch(25), chunk=25)
        rest = d.xipos[body].copy()
        box = cell.box
        in_box = rest[2] < box.floor_height + self.config.box.wall_height
        return {
            "first_contact": first.get("first_contact", np.full(3, np.nan)),
            "flight_time": first.get("flight_time", float("nan")),
            "com_at_first_contact": first.get("com_at_first_contact", np.full(3, np.nan)),
            "rest_position": rest,
            "rest_compartment": box.compartment_of(rest[:2]) if in_box else -1,
        }
