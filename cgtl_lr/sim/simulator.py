"""The simulated grasp-and-throw cell: bin sessions, the grasp and throw primitives, sensing.

`GraspThrowSimulator` is what the Gymnasium environment, the recorders and the evaluation
drive. One `reset` drops a cluttered bin; each attempt is `grasp(u, v, rotation)` then, if it
held something, `throw(target, speed)`. Motions are joint trajectories tracked by the UR3's
actuators; the object is held by finger friction alone and released by opening the fingers.
Results carry what a real cell measures (heightmaps, wrench, mass, landing pixel) and, kept
apart under `truth`, what only a simulator knows.

The simulator composes one object per job, rebuilt for each bin session: `CellDynamics`
(stepping, drag, gripper latency; dynamics.py), `WristSensor` and `CellViews` (sensing.py),
`GripContacts` (contacts.py), `GraspPrimitive` (grasp.py) and `ThrowPrimitive` (throw.py).
The names other modules import from here are re-exported.
"""

from __future__ import annotations

import mujoco
import numpy as np

from cgtl_lr.sim.actions import InvalidAction, validate_grasp_action, validate_speed
from cgtl_lr.sim.cameras import CellRenderer, Heightmap
from cgtl_lr.sim.cell import Cell, build_cell
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.contacts import GripContacts
from cgtl_lr.sim.dynamics import HOME_Q, CellDynamics, SimulationUnstable
from cgtl_lr.sim.grasp import GraspPrimitive, GraspResult
from cgtl_lr.sim.objects import ObjectSpec, load_object_set
from cgtl_lr.sim.perception import PinholeCamera
from cgtl_lr.sim.sensing import CellViews, VideoCapture, WristSensor
from cgtl_lr.sim.stopwatch import Stopwatch
from cgtl_lr.sim.throw import WRENCH_TRACE_LENGTH, ThrowPrimitive, ThrowResult, throw_geometry

__all__ = [
    "HOME_Q",
    "WRENCH_TRACE_LENGTH",
    "GraspResult",
    "GraspThrowSimulator",
    "InvalidAction",
    "SimulationUnstable",
    "ThrowResult",
]


class GraspThrowSimulator:
    def __init__(self, config: SceneConfig | None = None, objects: list[ObjectSpec] | None = None):
        self.config = config or SceneConfig()
        self.object_pool = objects if objects is not None else load_object_set(self.config.objects)
        self.cell: Cell | None = None
        self.data: mujoco.MjData | None = None
        self.renderer: CellRenderer | None = None
        self._rng = np.random.default_rng(0)
        self.in_bin = np.zeros(0, dtype=bool)
        self.timer = Stopwatch()
        self.video = VideoCapture()
        self.dynamics: CellDynamics | None = None
        self.wrist: WristSensor | None = None
        self.views: CellViews | None = None
        self.contacts: GripContacts | None = None
        self._grasp: GraspPrimitive | None = None
        self._throw: ThrowPrimitive | None = None

    @property
    def rng(self) -> np.random.Generator:
        """The session's random generator: object draw, drop poses, sensor and depth noise."""
        return self._rng

    @property
    def timing(self) -> dict[str, float]:
        """Seconds spent in physics, render and planning since this simulator was made."""
        return self.timer.totals

    # ----------------------------------------------------------------- scene
    def reset(self, seed: int | None = None, objects: list[ObjectSpec] | None = None) -> None:
        """New bin session: draw objects, drop them into the bin, let them settle."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        cfg, rng = self.config, self._rng
        if objects is None:
            n = cfg.num_objects
            if n < 1:
                raise ValueError(f"scene.num_objects: expected an integer >= 1, got {n}")
            replace = n > len(self.object_pool)
            idx = rng.choice(len(self.object_pool), size=n, replace=replace)
            objects = [self.object_pool[i] for i in idx]
        if self.renderer is not None:
            self.renderer.close()
        self.cell = build_cell(cfg, objects, rng)
        self.data = mujoco.MjData(self.cell.model)
        self.renderer = CellRenderer(self.cell)
        self.video.attach(self.renderer, self.data)
        self.dynamics = dyn = CellDynamics(self.cell, self.data, cfg, self.timer, self.video)
        self.wrist = WristSensor(dyn, cfg.sensor, rng)
        self.views = CellViews(dyn, self.renderer, cfg, rng, self.timer)
        self.contacts = GripContacts(self.cell)
        parts = (dyn, self.wrist, self.views, self.contacts, cfg, self.timer)
        self._grasp, self._throw = GraspPrimitive(*parts), ThrowPrimitive(*parts)
        dyn.settle_session()
        self.in_bin = dyn.objects_in_bin()

    def object_positions(self) -> np.ndarray:
        """(n, 3) centres of mass of the session's objects."""
        return self.dynamics.object_positions()

    @property
    def bin_empty(self) -> bool:
        return not bool(self.dynamics.objects_in_bin().any())

    def compartment_target(self, index: int) -> np.ndarray:
        return self.cell.box.compartment_center(index)

    def finger_width(self) -> float:
        return self.dynamics.finger_width()

    # ------------------------------------------------------------ primitives
    def validate_grasp_action(self, pixel, rotation_index) -> tuple[int, int, int]:
        return validate_grasp_action(self.config, pixel, rotation_index)

    def validate_speed(self, speed) -> float:
        return validate_speed(speed)

    def grasp(self, pixel, rotation_index) -> GraspResult:
        """Top-down grasp g = (u, phi): approach, descend, close, lift, weigh."""
        result = self._grasp(pixel, rotation_index)
        self._throw.held_offset = np.asarray(result.held_offset, float).copy()  # what the throw will hold
        self._after_attempt_step()
        return result

    def throw_geometry(self, target) -> dict:
        """p0, azimuth, release point, and distance / height from it to `target` (Eqs. 1-3)."""
        return throw_geometry(self.config.throw, target)

    def release_lever(self, target, offset) -> dict:
        """Where a point held at `offset` from the tool point leaves a throw toward `target`
        planned from the arm's pose now (`ThrowPrimitive.release_lever`)."""
        return self._throw.release_lever(target, offset)

    def throw(self, target, speed, target_compartment: int = -1) -> ThrowResult:
        """Throw the held object toward `target` at release speed ||v|| = `speed` [m/s]."""
        result = self._throw(target, speed, target_compartment)
        self._after_attempt_step()
        return result

    def _after_attempt_step(self) -> None:
        self.dynamics.update_bench_contacts()
        self.in_bin = self.dynamics.objects_in_bin()

    # ---------------------------------------------------------------- replay
    def snapshot(self) -> dict:
        """The session's state now: `restore(snapshot)` returns to it, so the same action can
        be tried again from the same moment (e.g. one grasped object thrown at several speeds)."""
        return {"dynamics": self.dynamics.snapshot(), "rng": self._rng.bit_generator.state,
                "in_bin": self.in_bin.copy(), "held_offset": self._throw.held_offset.copy()}

    def restore(self, snapshot: dict) -> None:
        self.dynamics.restore(snapshot["dynamics"])
        self._rng.bit_generator.state = snapshot["rng"]
        self.in_bin = snapshot["in_bin"].copy()
        self._throw.held_offset = snapshot["held_offset"].copy()
        self.views.forget()

    # --------------------------------------------------------------- sensing
    def observe(self, with_segmentation: bool = False) -> Heightmap:
        """The bin's RGB-D heightmap now (the same images for two calls at one step)."""
        return self.views.observe(with_segmentation)

    def measure_wrench(self, settle: float = 0.15, max_wait: float = 1.0) -> np.ndarray:
        """The wrist wrench averaged once it is steady, arm held where it is (see WristSensor)."""
        return self.wrist.measure(settle, max_wait)

    def landing_camera(self) -> PinholeCamera:
        return self.views.landing_camera()

    def side_view(self, width: int = 640, height: int = 480) -> np.ndarray:
        return self.views.side_view(width, height)

    def start_video(self, fps: float = 30.0, width: int = 640, height: int = 480) -> None:
        """Collect side-view frames at `fps` of simulated time until `stop_video()`."""
        dt = self.dynamics.dt if self.dynamics is not None else self.config.timestep
        self.video.start(fps, dt, width, height)

    def stop_video(self) -> list[np.ndarray]:
        return self.video.stop()
