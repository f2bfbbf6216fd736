"""The cell's dynamics: MuJoCo stepped under the arm's servo set-points, never teleported.

`CellDynamics` owns one bin session's `MjData` in time: it tracks joint trajectories and
holds poses, applies air drag to the objects, delays gripper commands by the drive's latency,
stops on diverging physics (`SimulationUnstable`), and keeps the objects' contact and sleep
modes right (bench top or bench box; never asleep in the hand). It also says where the
objects are and whether they are still in the bin.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import mujoco
import numpy as np

from cgtl_lr.sim import planning
from cgtl_lr.sim.cell import Cell
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.stopwatch import Stopwatch

# Joint configuration above the bin: elbow up, wrist down (the branch all grasps stay on).
HOME_Q = np.array([2.758, -1.654, 1.698, -1.614, -1.571, 2.758])
# Nothing in this cell moves this fast unless the physics diverged: m/s and rad/s.
UNSTABLE_LINEAR_SPEED = 20.0
UNSTABLE_ANGULAR_SPEED = 500.0
DRAG_MIN_SPEED = 0.02  # m/s; slower objects get no drag force (see CellDynamics.apply_drag)
STABILITY_CHECK_EVERY = 25  # steps between divergence checks while tracking a trajectory
# Contact bits of scene.xml: objects on the bench meet the bench's top plane, others its box.
ON_BENCH_AFFINITY, OFF_BENCH_AFFINITY = 1 | 2 | 4 | 8, 1 | 2 | 4 | 16


@dataclass
class DynamicsSnapshot:
    data: mujoco.MjData
    conaffinity: np.ndarray  # objects switch from the bench's top to its box as they leave it
    sleep_policy: np.ndarray
    step_count: int
    gripper_queue: list


class SimulationUnstable(RuntimeError):
    """The physics diverged (NaN or exploding velocities); the attempt is invalid."""


class StepListener(Protocol):
    """Told after every batch of physics steps of a motion that began while it was
    `recording` (the video capture)."""

    @property
    def recording(self) -> bool: ...

    def after_steps(self, step_count: int, steps_done: int) -> None: ...


class CellDynamics:
    def __init__(self, cell: Cell, data: mujoco.MjData, config: SceneConfig, stopwatch: Stopwatch,
                 listener: StepListener | None = None):
        self.cell, self.data, self.config = cell, data, config
        self.model = cell.model
        self.stopwatch = stopwatch
        self.listener = listener
        self.step_count = 0
        self._gripper_queue: list[tuple[int, float]] = []
        objects = cell.objects
        drag = config.drag.enabled
        self._k_linear = np.array([o.aero.k_linear for o in objects]) if drag else np.zeros(len(objects))
        self._k_quadratic = np.array([o.aero.k_quadratic for o in objects]) if drag else np.zeros(len(objects))
        # Numpy views into MjData for the hot loop (the ids are contiguous by construction).
        pos, vel = cell.position_actuators, cell.velocity_actuators
        assert np.all(np.diff(pos) == 1) and np.all(np.diff(vel) == 1)
        self._ctrl_pos = data.ctrl[pos[0]:pos[-1] + 1]
        self._ctrl_vel = data.ctrl[vel[0]:vel[-1] + 1]
        ids = cell.object_body_ids
        if len(ids) and np.all(np.diff(ids) == 1):
            self._object_cvel = data.cvel[ids[0]:ids[-1] + 1, 3:]
            self._object_force = data.xfrc_applied[ids[0]:ids[-1] + 1, :3]
        else:
            self._object_cvel = self._object_force = None

    @property
    def dt(self) -> float:
        return self.model.opt.timestep

    # ------------------------------------------------------------- state
    @property
    def arm_q(self) -> np.ndarray:
        return self.data.qpos[self.cell.arm_qpos_adr].copy()

    @property
    def arm_q_target(self) -> np.ndarray:
        return self.data.ctrl[self.cell.position_actuators].copy()

    def object_positions(self) -> np.ndarray:
        return self.data.xipos[self.cell.object_body_ids].copy()  # centres of mass

    def objects_in_bin(self) -> np.ndarray:
        cell = self.cell
        p = self.object_positions()
        inside = np.all(np.abs(p[:, :2] - cell.bin_center) < cell.bin_half, axis=1)
        return inside & (p[:, 2] > -0.01) & (p[:, 2] < self.config.bin.wall_height + 0.05)

    def finger_width(self) -> float:
        return float(self.data.qpos[self.cell.finger_qpos_adr].sum())

    # ----------------------------------------------------------- session
    def settle_session(self) -> None:
        """Arm at home, gripper open; simulate until the dropped objects are at rest."""
        cell, d = self.cell, self.data
        d.qpos[cell.arm_qpos_adr] = HOME_Q
        d.ctrl[cell.position_actuators] = HOME_Q
        d.ctrl[cell.gripper_actuator] = 1.0  # open
        d.qpos[cell.finger_qpos_adr] = self.config.gripper.open_width / 2
        mujoco.mj_forward(self.model, d)
        self.hold(HOME_Q, self.config.settle_time)
        self._settle_objects()
        self.update_bench_contacts()

    def _settle_objects(self, max_time: float = 3.0) -> None:
        """Keep simulating until the dropped objects are still (or max_time passes)."""
        steps = int(0.1 / self.dt)
        for _ in range(int(max_time / 0.1)):
            speeds = np.linalg.norm(self.data.cvel[self.cell.object_body_ids, 3:], axis=1)
            if speeds.size == 0 or speeds.max() < 0.01:
                break
            self.hold(self.arm_q_target, steps * self.dt)

    def set_sleep(self, obj: int, allowed: bool) -> None:
        """An object in the hand must never fall asleep: MuJoCo would keep waking it against
        the (never sleeping) arm, and every wake-up jolts the contact forces the wrist weighs."""
        tree = self.model.body_treeid[self.cell.object_body_ids[obj]]
        self.model.tree_sleep_policy[tree] = (mujoco.mjtSleepPolicy.mjSLEEP_AUTO_ALLOWED if allowed
                                              else mujoco.mjtSleepPolicy.mjSLEEP_NEVER)

    def leave_bench(self, obj: int) -> None:
        """Object `obj` may now be below the bench top: collide with the bench as a box."""
        start, end = self.cell.object_geom_ranges[obj]
        self.model.geom_conaffinity[start:end] = OFF_BENCH_AFFINITY

    def update_bench_contacts(self) -> None:
        """Objects that left the bench's footprint (or sank below its top) use its box."""
        bench = self.model.geom("workbench")
        centre, half = self.model.geom_pos[bench.id][:2], self.model.geom_size[bench.id][:2]
        p = self.object_positions()
        off = np.any(np.abs(p[:, :2] - centre) > half, axis=1) | (p[:, 2] < -0.005)
        for i in np.nonzero(off)[0]:
            self.leave_bench(int(i))

    # ----------------------------------------------------------- replay
    def snapshot(self) -> "DynamicsSnapshot":
        """Everything that decides how the session goes on from here (see `restore`)."""
        data = mujoco.MjData(self.model)
        mujoco.mj_copyData(data, self.model, self.data)
        return DynamicsSnapshot(data, self.model.geom_conaffinity.copy(),
                                self.model.tree_sleep_policy.copy(), self.step_count,
                                list(self._gripper_queue))

    def restore(self, snap: "DynamicsSnapshot") -> None:
        """Back to the moment of `snap`: the same physics follows from the same commands."""
        mujoco.mj_copyData(self.data, self.model, snap.data)  # in place: the views stay valid
        self.model.geom_conaffinity[:] = snap.conaffinity
        self.model.tree_sleep_policy[:] = snap.sleep_policy
        self.step_count = snap.step_count
        self._gripper_queue = list(snap.gripper_queue)

    # ----------------------------------------------------------- forces
    def apply_drag(self) -> None:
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

    def command_gripper(self, value: float, immediate: bool = False) -> None:
        """Queue an open (+1) / close (-1) command; it acts after the modelled latency."""
        delay = 0 if immediate else int(round(self.config.gripper.command_latency / self.dt))
        self._gripper_queue.append((self.step_count + delay, value))

    def _apply_gripper_commands(self) -> None:
        while self._gripper_queue and self._gripper_queue[0][0] <= self.step_count:
            self.data.ctrl[self.cell.gripper_actuator] = self._gripper_queue.pop(0)[1]

    def check_stable(self) -> None:
        d = self.data
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            raise SimulationUnstable("simulation state became NaN/Inf")
        lin = np.abs(d.cvel[:, 3:]).max()
        ang = np.abs(d.cvel[:, :3]).max()
        if lin > UNSTABLE_LINEAR_SPEED or ang > UNSTABLE_ANGULAR_SPEED:
            raise SimulationUnstable(f"velocities exploded ({lin:.1f} m/s, {ang:.1f} rad/s)")
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            raise SimulationUnstable("MuJoCo reported a bad acceleration (diverging physics)")

    # ---------------------------------------------------------- stepping
    def run(self, traj: planning.JointTrajectory, on_step: Callable[[int], bool | None] | None = None) -> None:
        """Track a joint trajectory sample by sample (servo set-points, never teleporting).

        `on_step(k)` runs after each physics step; returning True ends the run early.
        """
        model, d = self.model, self.data
        ctrl_pos, ctrl_vel = self._ctrl_pos, self._ctrl_vel
        # Recording starts and stops between motions, never during one.
        listener = self.listener if self.listener is not None and self.listener.recording else None
        q, qd = traj.q, traj.qd
        with self.stopwatch("physics"):
            for k in range(len(traj)):
                if self._gripper_queue:
                    self._apply_gripper_commands()
                ctrl_pos[:] = q[k]
                ctrl_vel[:] = qd[k]
                self.apply_drag()
                mujoco.mj_step(model, d)
                self.step_count += 1
                if self.step_count % STABILITY_CHECK_EVERY == 0:
                    self.check_stable()
                if listener is not None:
                    listener.after_steps(self.step_count, 1)
                if on_step is not None and on_step(k):
                    break
            self.check_stable()

    def hold(self, q, duration: float, on_chunk: Callable[[int], bool | None] | None = None,
             chunk: int = 5, on_step: Callable[[], None] | None = None) -> None:
        """Hold the arm at `q` for `duration` seconds, stepping physics `chunk` steps at a time.

        The set-point does not change, so MuJoCo steps in batches; the drag force is refreshed
        every chunk (10 ms), short against the objects' drag time constants (m/k > 0.5 s).
        `on_chunk(steps_done)` returning True ends the hold early. `on_step()` runs after every
        physics step inside a chunk (the same physics: the chunk's forces stay as they were).
        """
        model, d = self.model, self.data
        listener = self.listener if self.listener is not None and self.listener.recording else None
        self._ctrl_pos[:] = q
        self._ctrl_vel[:] = 0.0
        total = max(1, int(round(duration / self.dt)))
        done = 0
        with self.stopwatch("physics"):
            while done < total:
                n = min(chunk, total - done)
                self._apply_gripper_commands()
                self.apply_drag()
                if on_step is None:
                    mujoco.mj_step(model, d, nstep=n)
                else:
                    for _ in range(n):
                        mujoco.mj_step(model, d)
                        on_step()
                self.step_count += n
                done += n
                self.check_stable()
                if listener is not None:
                    listener.after_steps(self.step_count, n)
                if on_chunk is not None and on_chunk(done):
                    break
