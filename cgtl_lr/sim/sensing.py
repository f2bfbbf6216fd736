"""What the cell's sensors read: the wrist F/T sensor, the cameras, a video of the cell.

`WristSensor` turns MuJoCo's force/torque sensors into a real sensor's readings (bias and
noise from `SensorConfig`) and weighs a payload as a real cell does, arm at rest.
`CellViews` renders the bin heightmap (cached for the simulation step it shows), the box
camera before and after a throw, and the side view. `VideoCapture` collects side-view
frames at a fixed rate of simulated time while the dynamics steps.
"""

from __future__ import annotations

import mujoco
import numpy as np

from cgtl_lr.sim.cameras import CellRenderer, Heightmap
from cgtl_lr.sim.config import SceneConfig, SensorConfig
from cgtl_lr.sim.dynamics import CellDynamics
from cgtl_lr.sim.perception import PinholeCamera
from cgtl_lr.sim.stopwatch import Stopwatch

HIDDEN_GROUP = 5  # a geom group no camera of the cell renders
STEADY_WINDOW = 0.08  # s the reading must stay within STEADY_FZ before it is averaged
STEADY_FZ = 0.01  # N (1 g)


class WristSensor:
    def __init__(self, dynamics: CellDynamics, config: SensorConfig, rng: np.random.Generator):
        self.dynamics, self.config, self.rng = dynamics, config, rng
        cell = dynamics.cell
        self._force = slice(cell.ft_force_adr, cell.ft_force_adr + 3)
        self._torque = slice(cell.ft_torque_adr, cell.ft_torque_adr + 3)

    def load(self) -> np.ndarray:
        """The load on the sensor in its frame (z along the tool), without noise or bias.

        MuJoCo reports the force the parent exerts on the child; the load the tool puts on
        the sensor is its opposite, so a payload hanging below a downward tool reads +Fz.
        """
        s = self.dynamics.data.sensordata
        return -np.concatenate([s[self._force], s[self._torque]])

    def read(self) -> np.ndarray:
        """One reading: the load plus the sensor's fixed bias and Gaussian noise."""
        s = self.config
        wrench = self.load()
        noise = np.concatenate([self.rng.normal(0, s.force_noise_std, 3),
                                self.rng.normal(0, s.torque_noise_std, 3)])
        return wrench + np.concatenate([s.force_bias, s.torque_bias]) + noise

    def measure(self, settle: float = 0.15, max_wait: float = 1.0) -> np.ndarray:
        """Average of `samples` readings once the reading has stopped changing.

        As on a real cell, wait `settle` seconds, then until a payload swinging in the grip
        has calmed down (Fz steady to 10 mN, 1 g, over 80 ms), at most `max_wait` seconds.
        """
        dyn = self.dynamics
        q = dyn.arm_q_target
        dyn.hold(q, settle)
        window = max(2, int(STEADY_WINDOW / dyn.dt))
        recent: list[float] = []

        def steady(_done: int) -> bool:
            recent.append(float(self.load()[2]))
            return len(recent) >= window and np.ptp(recent[-window:]) < STEADY_FZ

        dyn.hold(q, max_wait, on_chunk=steady, chunk=1)
        readings: list[np.ndarray] = []
        dyn.hold(q, self.config.samples * dyn.dt, chunk=1,
                 on_chunk=lambda _done: readings.append(self.read()))
        return np.mean(readings, axis=0)


class CellViews:
    def __init__(self, dynamics: CellDynamics, renderer: CellRenderer, config: SceneConfig,
                 rng: np.random.Generator, stopwatch: Stopwatch):
        self.dynamics, self.renderer, self.config = dynamics, renderer, config
        self.rng, self.stopwatch = rng, stopwatch
        self._observed: tuple[int, Heightmap] | None = None

    def observe(self, with_segmentation: bool = False) -> Heightmap:
        """The bin's RGB-D heightmap now. Nothing moves between two calls at the same
        simulation step, so the second call returns the first one's images."""
        data, step = self.dynamics.data, self.dynamics.step_count
        cached = self._observed
        if cached is not None and cached[0] == step:
            hm = cached[1]
            if with_segmentation and hm.segmentation is None:
                with self.stopwatch("render"):
                    hm.segmentation = self.renderer.heightmap_segmentation(data)
            return hm
        with self.stopwatch("render"):
            hm = self.renderer.heightmap(data, self.rng, with_segmentation=with_segmentation)
        self._observed = (step, hm)
        return hm

    def forget(self) -> None:
        """Drop the cached heightmap (the state was restored: the step count repeats)."""
        self._observed = None

    def observe_without(self, obj: int) -> Heightmap:
        """The heightmap with object `obj` left out (-1: all in), as if carried out of view."""
        if obj < 0:
            return self.observe()
        model = self.dynamics.model
        start, end = self.dynamics.cell.object_geom_ranges[obj]
        groups = model.geom_group[start:end].copy()
        model.geom_group[start:end] = HIDDEN_GROUP
        try:
            with self.stopwatch("render"):
                hm = self.renderer.heightmap(self.dynamics.data, self.rng)
        finally:
            model.geom_group[start:end] = groups
        return hm

    def landing_camera(self) -> PinholeCamera:
        cell = self.dynamics.cell
        size = self.config.camera.landing_size
        return PinholeCamera(cell.model.cam_pos[cell.landing_camera].copy(),
                             self.config.camera.landing_fovy_deg, size, size)

    def landing_view(self, with_depth: bool = True):
        """The box camera's colour image, and with `with_depth` its distances: (rgb, distance)."""
        with self.stopwatch("render"):
            return self.renderer.landing_view(self.dynamics.data, with_depth)

    def side_view(self, width: int = 640, height: int = 480) -> np.ndarray:
        return self.renderer.side_view(self.dynamics.data, width, height)


class BoxCameraBurst:
    """A burst of box-camera depth frames, `1 / rate` seconds apart, from the moment it starts.

    Like a high-speed camera's ring buffer, every frame is taken; the detector reads only the
    ones it asks for. The simulator keeps each frame's state (the joint positions, a few
    hundred numbers) and renders a frame the first time it is read, from a copy of the state,
    so looking at a frame never disturbs the physics.
    """

    def __init__(self, views: "CellViews", capacity: int, every: int, size: int):
        self.views, self.capacity, self.every, self.size = views, capacity, every, size
        model = views.dynamics.model
        self._scratch = mujoco.MjData(model)
        self._states: list[np.ndarray] = []
        self._steps = 0
        self._rendered: dict[int, np.ndarray] = {}

    @classmethod
    def for_scene(cls, views: "CellViews") -> "BoxCameraBurst":
        cam, dt = views.config.camera, views.dynamics.dt
        every = max(1, int(round(1.0 / (cam.burst_rate * dt))))
        capacity = int(round(cam.burst_duration / (every * dt)))
        return cls(views, capacity, every, cam.burst_size or cam.landing_size)

    @property
    def recording(self) -> bool:
        return len(self._states) < self.capacity

    @property
    def steps_left(self) -> int:
        """Physics steps until the last frame is taken."""
        return max(0, (self.capacity - len(self._states)) * self.every - self._steps % self.every)

    @property
    def frame_interval(self) -> float:
        return self.every * self.views.dynamics.dt

    def __len__(self) -> int:
        return len(self._states)

    def after_step(self) -> None:
        """Called after every physics step since the burst started: keeps every `every`-th."""
        if self._steps % self.every == 0 and self.recording:
            self._states.append(self.views.dynamics.data.qpos.copy())
        self._steps += 1

    def frame(self, i: int) -> np.ndarray:
        """Frame i's distances along the optical axis [m]."""
        if i not in self._rendered:
            model = self.views.dynamics.model
            self._scratch.qpos[:] = self._states[i]
            mujoco.mj_kinematics(model, self._scratch)
            with self.views.stopwatch("render"):
                self._rendered[i] = self.views.renderer.landing_distance(self._scratch, self.size)
        return self._rendered[i]

    def camera(self) -> PinholeCamera:
        """The box camera at the burst's frame size."""
        cam = self.views.landing_camera()
        return PinholeCamera(cam.position, cam.fovy_deg, self.size, self.size)

    def before(self) -> np.ndarray:
        """The box camera's distances now (before the throw), at the burst's frame size."""
        with self.views.stopwatch("render"):
            return self.views.renderer.landing_distance(self.views.dynamics.data, self.size)


class VideoCapture:
    """Side-view frames every `1 / fps` s of simulated time, between `start` and `stop`."""

    def __init__(self):
        self._frames: list[np.ndarray] | None = None
        self._every = 1  # physics steps per frame
        self._size = (640, 480)
        self._renderer: CellRenderer | None = None
        self._data: mujoco.MjData | None = None

    def attach(self, renderer: CellRenderer, data: mujoco.MjData) -> None:
        """Film this bin session (a recording carries on across bin resets)."""
        self._renderer, self._data = renderer, data

    @property
    def recording(self) -> bool:
        return self._frames is not None

    def start(self, fps: float, dt: float, width: int, height: int) -> None:
        self._frames = []
        self._every = max(1, int(round(1.0 / (fps * dt))))
        self._size = (width, height)

    def stop(self) -> list[np.ndarray]:
        frames, self._frames = self._frames or [], None
        return frames

    def after_steps(self, step_count: int, steps_done: int) -> None:
        """A frame when the last `steps_done` steps crossed a frame boundary."""
        if step_count // self._every != (step_count - steps_done) // self._every:
            self._frames.append(self._renderer.side_view(self._data, *self._size))
