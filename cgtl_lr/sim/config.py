"""Configuration of the simulated cell: layout, sensors, grasp and throw primitives.

Plain draccus-compatible dataclasses. Defaults describe the paper's cell (UR3, a bin in reach,
an eight-compartment box outside it); scene files under `recorders/scenes/` override them.
Positions are metres in the robot base frame (the UR3 base sits at the world origin).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class BinConfig:
    center: tuple[float, float] = (0.30, 0.0)  # bin floor centre (x, y)
    inner_size: float = 0.28  # square inner side [m]; the heightmap covers exactly this
    wall_height: float = 0.06
    wall_thickness: float = 0.01


@dataclass
class BoxConfig:
    """The storage box: rows x columns compartments, outside the UR3's 0.5 m reach."""

    center: tuple[float, float] = (0.0, 0.70)
    floor_z: float = -0.30  # the box stands on the floor, below the robot's workbench (z = 0)
    yaw_deg: float = 0.0
    rows: int = 2  # along the box's local y (away from the robot)
    columns: int = 4  # along the box's local x
    compartment_size: float = 0.11  # inner side of each square compartment [m]
    wall_height: float = 0.07
    wall_thickness: float = 0.008


@dataclass
class CameraConfig:
    heightmap_size: int = 224  # pixels a side of the bin heightmaps
    heightmap_camera_height: float = 0.6  # orthographic camera above the bin floor [m]
    landing_size: int = 224  # pixels a side of the landing-zone images
    landing_camera_height: float = 1.1  # perspective camera above the box floor [m]
    landing_fovy_deg: float = 30.0
    depth_noise_std: float = 0.0  # [m], Gaussian, per pixel
    # The box camera's burst during a throw (depth frames, for the touch-down and where the
    # object goes after it): frames per second, seconds from the end of the throw motion (1.2:
    # most objects have come to rest within it), pixels a side (0: landing_size; 160 keeps the
    # touch-down as close as 224 does at two thirds of the rendering). Only the frames the
    # detectors look at are rendered.
    burst_rate: float = 500.0
    burst_duration: float = 1.2
    burst_size: int = 160


@dataclass
class SensorConfig:
    """Six-axis wrist F/T sensor (force in N, torque in N m) with noise and a fixed bias."""

    force_noise_std: float = 0.004
    torque_noise_std: float = 0.0002
    force_bias: tuple[float, float, float] = (0.35, -0.2, 1.1)
    torque_bias: tuple[float, float, float] = (0.01, -0.015, 0.004)
    samples: int = 15  # readings averaged for one measurement (arm at rest)


@dataclass
class GripperConfig:
    grip_force: float = 30.0  # N per finger
    command_latency: float = 0.03  # s from command to the drive reacting (modelled delay)
    open_width: float = 0.085  # m between the pads when open
    success_min_width: float = 0.002  # closed tighter than this = nothing between the fingers
    success_min_mass: float = 0.005  # kg the wrist must weigh after the lift (objects: >= 10 g)
    # A heavier reading is the arm pressing on the bin or a neighbour (a collision), not a lift:
    # the object sets stay far below it and the UR3's payload is 3 kg.
    success_max_mass: float = 1.0


@dataclass
class GraspConfig:
    rotations: int = 18  # grasp angles phi_i = i * 180 / rotations degrees
    approach_height: float = 0.07  # above the grasp point, before descending [m]
    depth_below_surface: float = 0.03  # fingertips go at least this far below the local top [m]
    depth_fraction: float = 0.6  # ... and this share of the local height, for tall objects
    min_tip_clearance: float = 0.002  # fingertips stay this far above the bin floor [m]
    lift_height: float = 0.15  # TCP height after the lift, above the bin floor [m]
    speed_scale: float = 1.0  # fraction of the joint speed limits for free moves
    line_speed: float = 0.5  # m/s of the tool when descending and lifting
    line_acceleration: float = 5.0  # m/s^2
    close_time: float = 0.4  # s at most for the fingers to close (they stop on the object)


CENTRE_FORWARD = ("never", "beyond_reach", "always")  # ThrowConfig.centre_forward's choices


@dataclass
class ThrowConfig:
    """The paper's throw t = (r, v, p0, alpha), Eqs. 1-3."""

    p0_radius: float = 0.22  # horizontal distance of p0 from the base axis, toward the target
    p0_height: float = 0.14  # TCP height of p0 above the workbench [m]
    release_distance: float = 0.18  # c_d: distance along the throw line from p0 to r [m]
    # Release direction above the horizontal. The paper gives none; 45 until 2026-12-24. The box
    # lies below the release, so a flatter throw reaches it slower and with a shorter flight:
    # at 31 LTR hit 86.7 % of 360 replayed grasps against 81.7 % at 45 (README, "A flatter release").
    elevation_deg: float = 31.0
    wind_up_deg: float = 40.0  # the wrist is cocked back this far at p0 and flicks forward
    acceleration_fraction: float = 0.7  # share of c_d spent accelerating (from rest at p0)
    # How the fingers let go (README, "Letting go while the tool cruises"; until 2026-12-24 they
    # started to open as the tool reached r and the arm braked over 0.06 m at once: the pads,
    # 2-8 ms from clearing the object, dragged it, 1.4 % slower, and 6-9 % of throws were hit
    # again by the fingers). Now they start `release_lead` s (beyond the command latency) before
    # r, so that the object leaves about at r; the tool keeps its speed `cruise_past_release` m
    # past r and brakes over `follow_through` m.
    release_lead: float = 0.005
    cruise_past_release: float = 0.015
    follow_through: float = 0.10
    max_speed: float = 4.0  # never command more than this [m/s]
    flight_timeout: float = 1.6  # s to wait for the object to land and settle
    # The landing is the image difference's region where the box camera's burst last saw the
    # object after its touch-down, none when the burst saw no touch-down (true); or the
    # largest changed region (false: the paper's detector, which picks whatever the landing
    # knocked when that is larger). On 321 throws of a trained CGTL (2026-12-22, 4 x 50 attempts
    # on the seen and the unseen objects) the landing's compartment was the one the object
    # rested in for 93.8 % of them, against 85.4 % (README, Evaluation).
    landing_follow: bool = True
    # With landing_follow, a throw whose touch-down the burst did not see gets the largest
    # changed region, colour or depth (true), or no landing (false). Tried on 2026-12-24, not
    # adopted: it found objects at rest in the target whose touch-down the burst missed, but it
    # also gave throws that left the box a compartment. Over 16 evaluations whose physics it
    # does not change it agreed with the truth in 8 throws more and 29 fewer (README, Evaluation).
    landing_fallback: bool = False
    # Of the two wrist turns that put the fingers across the throw, which one: the nearer in
    # joint space ("never"), or the one that holds the object's centre ahead of the tool point,
    # as the wrist's torque measured it after the lift, so that an off-centre grasp throws
    # farther at the same speed (the paper's Fig. 8): for every throw ("always"), or only where
    # a drag-free throw with the nearer turn needs more than `throw.CENTRE_FORWARD_REACH` of the
    # arm's fastest ("beyond_reach"). A centre within `throw.CENTRE_FORWARD_MIN_OFFSET` of the
    # tool point keeps the nearer turn. Replayed at the true k, 150 heuristic grasps (README,
    # "Holding the centre forward"): "always" 54.7 -> 60.7 % at the far position, but 88.7 ->
    # 86.0 % at the box's own.
    centre_forward: str = "beyond_reach"

    def check(self) -> None:
        """Raise a one-line ValueError naming the release field that cannot be thrown with."""
        cruise = (1.0 - self.acceleration_fraction) * self.release_distance / self.max_speed  # s, at the fastest
        if not (isinstance(self.release_lead, (int, float)) and 0.0 <= self.release_lead <= cruise):
            raise ValueError(f"scene.throw.release_lead: expected seconds in [0, {cruise:.4f}] (the cruise "
                             f"before r at max_speed), got {self.release_lead!r}")
        if not (isinstance(self.cruise_past_release, (int, float)) and self.cruise_past_release >= 0.0):
            raise ValueError(f"scene.throw.cruise_past_release: expected metres >= 0, got {self.cruise_past_release!r}")
        if not (isinstance(self.follow_through, (int, float)) and self.follow_through > 0.0):
            raise ValueError(f"scene.throw.follow_through: expected metres > 0, got {self.follow_through!r}")
        if self.centre_forward not in CENTRE_FORWARD:
            raise ValueError(f"scene.throw.centre_forward: expected one of {', '.join(CENTRE_FORWARD)}, "
                             f"got {self.centre_forward!r}")


@dataclass
class DragConfig:
    enabled: bool = True
    # Objects with no aero block in their spec get these (N s/m and N s^2/m^2).
    default_k_linear: float = 0.04
    default_k_quadratic: float = 0.01


@dataclass
class SceneConfig:
    objects: str = "seen"  # an object-set name under datasets/objects/, or a directory
    num_objects: int = 8
    bin: BinConfig = field(default_factory=BinConfig)
    box: BoxConfig = field(default_factory=BoxConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)
    throw: ThrowConfig = field(default_factory=ThrowConfig)
    drag: DragConfig = field(default_factory=DragConfig)
    box_offset: tuple[float, float] = (0.0, 0.0)  # moves the box (new/far position splits)
    drop_height: float = 0.12  # objects are dropped from this high above the bin floor
    settle_time: float = 1.0  # s of simulation after the drop
    timestep: float = 0.002
    # MuJoCo's noslip solver passes after the main solver (0: off). Soft contacts let a pinched
    # object creep and spin out of the fingers: with the CGTL checkpoints on the seen objects
    # 15 of 501 throws held nothing by the throw (lost on the way to p0); with 5 passes, 6 of
    # 505. The default since 2026-12-24, 22:45, with the new release (README, Evaluation,
    # "Objects lost on the way"): heuristic throws at the true k replayed from the same states
    # rest in the target in 18 more and 2 fewer of 300.
    noslip_iterations: int = 5
