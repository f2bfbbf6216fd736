"""Builds the MuJoCo model of one bin session: the cell scene, the bin, the box, cameras, objects.

`scene.xml` (which includes the UR3) holds what never changes; this module adds what a scene
config decides (bin and box placement, compartment grid, camera resolution) and the objects
drawn for the session, through MjSpec, then compiles. One compiled model per bin session.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from cgtl_lr.paths import MODELS_ROOT
from cgtl_lr.physics import GRAVITY
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.kinematics import JOINT_NAMES
from cgtl_lr.sim.objects import ObjectSpec

SCENE_XML = MODELS_ROOT / "cell" / "scene.xml"
ARM_ACTUATORS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
GRIPPER_BODIES = ("gripper_base", "left_finger", "right_finger")  # what can touch a held object
FINGER_PADS = ("left_pad", "right_pad")  # the geoms that pinch it

# Geom groups: 0 objects, 1 environment, 2 arm visuals, 3 gripper. Cameras that must not see the
# arm (the heightmap and box cameras, as if the arm had moved out of view) render 0 and 1 only.
OBJECT_GROUP, ENVIRONMENT_GROUP, ARM_GROUP, GRIPPER_GROUP = 0, 1, 2, 3


def look_at_quat(pos, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion of a MuJoCo camera at `pos` looking at `target` (cameras look along -z)."""
    pos, target, up = (np.asarray(v, dtype=float) for v in (pos, target, up))
    z = pos - target
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    if np.linalg.norm(x) < 1e-9:  # looking straight down: keep world x to the image right
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, z]).ravel())
    return quat


@dataclass
class BoxLayout:
    """Geometry of the storage box in the world frame."""

    center: np.ndarray  # (2,) box centre on the table
    yaw: float
    rows: int
    columns: int
    compartment_size: float
    wall_thickness: float
    floor_height: float  # z of the compartment floors

    @property
    def pitch(self) -> float:
        return self.compartment_size + self.wall_thickness

    @property
    def outer_size(self) -> tuple[float, float]:
        return (
            self.columns * self.pitch + self.wall_thickness,
            self.rows * self.pitch + self.wall_thickness,
        )

    def _to_world(self, local_xy: np.ndarray) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        rot = np.array([[c, -s], [s, c]])
        return self.center + local_xy @ rot.T

    def _to_local(self, world_xy: np.ndarray) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        rot = np.array([[c, -s], [s, c]])
        return (np.asarray(world_xy, dtype=float) - self.center) @ rot

    def compartment_center(self, index: int) -> np.ndarray:
        """World (x, y, z) of compartment `index` (row-major: row * columns + column)."""
        if not 0 <= index < self.rows * self.columns:
            raise ValueError(
                f"compartment: expected an index in [0, {self.rows * self.columns - 1}], got {index}"
            )
        row, col = divmod(index, self.columns)
        local = np.array(
            [(col - (self.columns - 1) / 2) * self.pitch, (row - (self.rows - 1) / 2) * self.pitch]
        )
        return np.append(self._to_world(local), self.floor_height)

    def offset_from(self, index: int, world_xy) -> np.ndarray:
        """(dx, dy) [m] of the point (x, y) from compartment `index`'s centre in the box's frame:
        dx along its columns, dy along its rows (away from the robot)."""
        center = self.compartment_center(index)[:2]
        return self._to_local(np.asarray(world_xy, dtype=float)[:2]) - self._to_local(center)

    def compartment_of(self, world_xy) -> int:
        """Compartment index containing (x, y), or -1 outside every compartment's inner area."""
        local = self._to_local(np.asarray(world_xy, dtype=float)[:2])
        col_f = local[0] / self.pitch + self.columns / 2
        row_f = local[1] / self.pitch + self.rows / 2
        col, row = int(np.floor(col_f)), int(np.floor(row_f))
        if not (0 <= col < self.columns and 0 <= row < self.rows):
            return -1
        center = self.compartment_center(row * self.columns + col)[:2]
        offset = np.abs(self._to_local(world_xy) - self._to_local(center))
        if np.any(offset > self.compartment_size / 2):
            return -1  # on a wall
        return row * self.columns + col

    @property
    def num_compartments(self) -> int:
        return self.rows * self.columns


@dataclass
class Cell:
    """A compiled cell with the ids the simulator needs."""

    model: mujoco.MjModel
    config: SceneConfig
    objects: list[ObjectSpec]
    object_body_ids: np.ndarray
    object_qpos_adr: np.ndarray  # first qpos index of each object's free joint
    object_dof_adr: np.ndarray
    object_geom_ranges: list[tuple[int, int]]  # [start, end) geom ids of each object
    box: BoxLayout
    bin_center: np.ndarray
    bin_half: float
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray
    position_actuators: np.ndarray
    velocity_actuators: np.ndarray
    gripper_actuator: int
    finger_qpos_adr: np.ndarray
    gripper_body_ids: np.ndarray  # GRIPPER_BODIES
    finger_body_ids: np.ndarray  # (left, right): the bodies carrying FINGER_PADS
    tcp_site: int
    flange_site: int
    ft_force_adr: int
    ft_torque_adr: int
    heightmap_camera: int
    landing_camera: int
    side_camera: int
    tcp_offset: np.ndarray  # TCP in the flange frame

    @property
    def num_objects(self) -> int:
        return len(self.objects)


def _add_bin(spec: mujoco.MjSpec, cfg: SceneConfig) -> None:
    b = cfg.bin
    cx, cy = b.center
    half, t, h = b.inner_size / 2, b.wall_thickness, b.wall_height
    body = spec.worldbody.add_body(name="bin", pos=[cx, cy, 0.0])
    env = spec.find_default("environment")
    # The bin's floor is the workbench top; this plate only colours it (no second contact).
    body.add_geom(name="bin_floor", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half + t, half + t, 0.002],
                  pos=[0, 0, -0.0019], rgba=[0.33, 0.36, 0.33, 1], default=env, contype=0,
                  conaffinity=0)
    wall = spec.find_default("bin_wall")
    for i, (x, y, sx, sy) in enumerate(
        [(half + t / 2, 0, t / 2, half + t), (-half - t / 2, 0, t / 2, half + t),
         (0, half + t / 2, half, t / 2), (0, -half - t / 2, half, t / 2)]
    ):
        body.add_geom(name=f"bin_wall_{i}", type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx, sy, h / 2],
                      pos=[x, y, h / 2], default=wall)


def _add_box(spec: mujoco.MjSpec, layout: BoxLayout, height: float) -> None:
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 0.0, 1.0]), layout.yaw)
    body = spec.worldbody.add_body(name="storage_box", pos=[*layout.center, 0.0], quat=quat)
    base = layout.floor_height - 0.005  # the floor the box stands on
    wall = spec.find_default("box_wall")
    sx, sy = layout.outer_size
    t = layout.wall_thickness
    body.add_geom(name="box_floor", type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx / 2, sy / 2, 0.0025],
                  pos=[0, 0, layout.floor_height - 0.0025], rgba=[0.16, 0.2, 0.19, 1],
                  default=spec.find_default("environment"))
    for col in range(layout.columns + 1):  # walls across x (between columns)
        x = (col - layout.columns / 2) * layout.pitch
        body.add_geom(name=f"box_xwall_{col}", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[t / 2, sy / 2, height / 2], pos=[x, 0, base + height / 2], default=wall)
    for row in range(layout.rows + 1):
        y = (row - layout.rows / 2) * layout.pitch
        body.add_geom(name=f"box_ywall_{row}", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=[sx / 2, t / 2, height / 2], pos=[0, y, base + height / 2], default=wall)


def _add_cameras(spec: mujoco.MjSpec, cfg: SceneConfig, layout: BoxLayout) -> None:
    cam = cfg.camera
    cx, cy = cfg.bin.center
    spec.worldbody.add_camera(
        name="heightmap", pos=[cx, cy, cam.heightmap_camera_height], quat=[1, 0, 0, 0],
        proj=mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC, fovy=cfg.bin.inner_size,
        resolution=[cam.heightmap_size, cam.heightmap_size],
    )
    bx, by = layout.center
    spec.worldbody.add_camera(
        name="landing", pos=[bx, by, layout.floor_height + cam.landing_camera_height],
        quat=[1, 0, 0, 0], fovy=cam.landing_fovy_deg,
        resolution=[cam.landing_size, cam.landing_size],
    )
    side_pos = [1.25, 0.05, 0.45]
    spec.worldbody.add_camera(name="side", pos=side_pos,
                              quat=look_at_quat(side_pos, [0.1, 0.42, -0.1]), fovy=58)


def _add_object(spec: mujoco.MjSpec, index: int, obj: ObjectSpec, pos, quat) -> None:
    body = spec.worldbody.add_body(name=f"object_{index}", pos=list(pos), quat=list(quat))
    body.add_freejoint(name=f"object_{index}_joint")
    cls = spec.find_default("object")
    for j, part in enumerate(obj.parts):
        q = np.zeros(4)
        mujoco.mju_euler2Quat(q, np.deg2rad(part.euler_deg), "xyz")
        body.add_geom(
            name=f"object_{index}_part_{j}",
            type=getattr(mujoco.mjtGeom, f"mjGEOM_{part.shape.upper()}"),
            size=part.mujoco_size, pos=list(part.pos), quat=q, density=part.density,
            rgba=list(part.rgba), friction=[obj.friction, 0.005, 0.0002], default=cls,
        )


def box_layout(cfg: SceneConfig) -> BoxLayout:
    b = cfg.box
    center = np.asarray(b.center, dtype=float) + np.asarray(cfg.box_offset, dtype=float)
    return BoxLayout(center, np.deg2rad(b.yaw_deg), b.rows, b.columns, b.compartment_size,
                     b.wall_thickness, floor_height=b.floor_z + 0.005)


def drop_poses(cfg: SceneConfig, objects: list[ObjectSpec], rng: np.random.Generator):
    """Start poses above the bin: a staggered grid of layers so no two objects overlap."""
    half = cfg.bin.inner_size / 2
    cx, cy = cfg.bin.center
    cells = [(-0.5, -0.5), (0.5, 0.5), (0.5, -0.5), (-0.5, 0.5)]
    order = rng.permutation(len(objects))
    poses = [None] * len(objects)
    z = cfg.drop_height
    for k, idx in enumerate(order):
        layer, slot = divmod(k, len(cells))
        radius = objects[idx].bounding_radius
        if slot == 0 and layer > 0:
            z += 2 * max(o.bounding_radius for o in objects) + 0.01
        jitter = rng.uniform(-1, 1, 2) * max(0.0, half / 2 - radius) * 0.6
        x = cx + cells[slot][0] * half + jitter[0]
        y = cy + cells[slot][1] * half + jitter[1]
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        poses[idx] = ((x, y, z + radius), quat)
    return poses


def build_cell(cfg: SceneConfig, objects: list[ObjectSpec], rng: np.random.Generator) -> Cell:
    spec = mujoco.MjSpec.from_file(str(SCENE_XML))
    spec.option.timestep = cfg.timestep
    if not isinstance(cfg.noslip_iterations, int) or cfg.noslip_iterations < 0:
        raise ValueError(f"scene.noslip_iterations: expected an integer >= 0, got {cfg.noslip_iterations!r}")
    spec.option.noslip_iterations = cfg.noslip_iterations
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    gripper = spec.actuator("gripper")
    gripper.gear[0] = cfg.gripper.grip_force
    _add_bin(spec, cfg)
    layout = box_layout(cfg)
    _add_box(spec, layout, cfg.box.wall_height)
    _add_cameras(spec, cfg, layout)
    for i, (obj, (pos, quat)) in enumerate(zip(objects, drop_poses(cfg, objects, rng))):
        _add_object(spec, i, obj, pos, quat)
    model = spec.compile()

    def jid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def aid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    body_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"object_{i}")
                         for i in range(len(objects))], dtype=int)
    geom_ranges = [(int(model.body_geomadr[b]), int(model.body_geomadr[b] + model.body_geomnum[b]))
                   for b in body_ids]
    obj_joints = [jid(f"object_{i}_joint") for i in range(len(objects))]
    arm_joints = [jid(n) for n in JOINT_NAMES]
    flange = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "flange")
    tcp = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
    # TCP offset in the flange frame, read from the compiled model (both sites on fixed bodies).
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    rf = data.site_xmat[flange].reshape(3, 3)
    tcp_offset = rf.T @ (data.site_xpos[tcp] - data.site_xpos[flange])
    cam = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, n)  # noqa: E731
    sensor_adr = lambda n: int(model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, n)])  # noqa: E731
    return Cell(
        model=model, config=cfg, objects=list(objects), object_body_ids=body_ids,
        object_qpos_adr=np.array([model.jnt_qposadr[j] for j in obj_joints], dtype=int),
        object_dof_adr=np.array([model.jnt_dofadr[j] for j in obj_joints], dtype=int),
        object_geom_ranges=geom_ranges, box=layout,
        bin_center=np.asarray(cfg.bin.center, dtype=float), bin_half=cfg.bin.inner_size / 2,
        arm_qpos_adr=np.array([model.jnt_qposadr[j] for j in arm_joints], dtype=int),
        arm_dof_adr=np.array([model.jnt_dofadr[j] for j in arm_joints], dtype=int),
        position_actuators=np.array([aid(n) for n in ARM_ACTUATORS], dtype=int),
        velocity_actuators=np.array([aid(n + "_velocity") for n in ARM_ACTUATORS], dtype=int),
        gripper_actuator=aid("gripper"),
        finger_qpos_adr=np.array([model.jnt_qposadr[jid("left_finger_joint")],
                                  model.jnt_qposadr[jid("right_finger_joint")]], dtype=int),
        gripper_body_ids=np.array([model.body(n).id for n in GRIPPER_BODIES], dtype=int),
        finger_body_ids=np.array([model.geom_bodyid[model.geom(n).id] for n in FINGER_PADS], dtype=int),
        tcp_site=tcp, flange_site=flange,
        ft_force_adr=sensor_adr("ft_force"), ft_torque_adr=sensor_adr("ft_torque"),
        heightmap_camera=cam("heightmap"), landing_camera=cam("landing"), side_camera=cam("side"),
        tcp_offset=tcp_offset,
    )
