"""One grasp-throw attempt as one typed record, and running one in the Gymnasium env.

`Attempt` is the single representation of an attempt everywhere after the policy decides: the
simulator's results become one (`run_attempt`), the recorder writes one as a dataset frame and
reads frames back as attempts (`cgtl_lr.recorders.frames`), the replay buffers and the
evaluation take them as they are. Pixels are (u, v) = (column, row) of the heightmap in every
field, validated integers; a grasp rotation is an index i of phi = i * 180 deg / rotations.

An attempt is the env's two steps: a grasp, then - only when the wrist weighed something - a
throw. The throw sees what a real cell's throw agent sees: the heightmaps taken before the
grasp, the measured mass and wrench, and the grasped object's mask (heightmap difference).
What only a simulator knows sits apart in `Attempt.truth` (None for a real robot's data).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from cgtl_lr.rollout.hindsight import throw_labels
from cgtl_lr.sim.actions import rotation_angle
from cgtl_lr.sim.calibration import calibrated_k, fitted_linear_k
from cgtl_lr.sim.simulator import InvalidAction

logger = logging.getLogger(__name__)

NAN3 = (math.nan, math.nan, math.nan)
# The throw observation's simulator-only entry: the held object's own calibrated linear k
# (cgtl_lr.sim.calibration.calibrated_k), for the scripted policy's `true_k` reference.
SIM_CALIBRATED_K = "sim.calibrated_k"


@dataclass(frozen=True)
class GraspDecision:
    pixel: tuple[int, int]  # (u, v) = (column, row) in the heightmap
    rotation: int  # index i of phi = i * 180 / rotations degrees


@dataclass(frozen=True)
class ThrowDecision:
    speed: float  # ||v|| = v_r + v_c [m/s], what the policy commands
    reference_speed: float  # v_r
    compensation_speed: float = 0.0  # v_c


@dataclass
class GraspOutcome:
    """What the cell measured of the grasp (a real robot measures all of it)."""

    success: bool  # the fingers stopped on something and the wrist weighed it
    mass: float  # kg, paper Eq. 7
    wrench: np.ndarray  # (6,) after the lift, arm at rest
    wrench_tare: np.ndarray  # (6,) before the grasp
    mask: np.ndarray  # (H, W) uint8: the grasped object's pixels (heightmap difference)
    position: np.ndarray  # (3,) TCP position at the grasp [m]
    angle: float  # rad, the finger closing axis in the world xy plane


@dataclass
class ThrowOutcome:
    """What the cell measured of the throw."""

    executed_speed: float  # m/s the arm ran (a request above the UR3's limit runs slower)
    overspeed: bool
    landing_detected: bool  # the box camera found where it landed
    landing_pixel: np.ndarray  # (2,) (u, v) in the box camera image, NaN when not detected
    landing_position: np.ndarray  # (3,) [m], NaN when not detected
    success: bool  # landed in the target compartment
    landing_error: float  # m, horizontal distance from the detected landing to the target
    landing_compartment: int  # the compartment of the detected landing (-1: none, or unknown)
    release_position: np.ndarray  # (3,) planned release point r
    release_distance: float  # horizontal distance r -> target [m]
    release_height: float  # target height relative to r [m]
    azimuth: float  # rad
    wrench_trace: np.ndarray  # (64, 6) wrist wrench during the throw
    # Where it first arrived at the box (the box camera's burst; NaN when not seen), and what
    # the throw teaches from it (cgtl_lr.rollout.hindsight; NaN when no touch-down explains it).
    touchdown_detected: bool = False
    touchdown_position: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    range_error: float = math.nan  # m, signed along the throw (+ beyond the target)
    lateral_error: float = math.nan  # m, + left of the throw line
    hindsight_speed: float = math.nan  # m/s that would have reached the target
    # where the held object's estimated centre left, from the robot's kinematics (throw frame:
    # forward, left, up; `cgtl_lr.physics.held_release`): its offset from r [m] and its velocity
    # per unit release speed less the throw line's direction; NaN when unknown
    lever_offset: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    lever_velocity: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))


@dataclass
class SimTruth:
    """Simulator ground truth of an attempt (`sim.*` features)."""

    object_id: int = -1  # the held object's index in the object pool (-1: none)
    object_name: str = ""
    true_mass: float = math.nan
    k_linear: float = math.nan
    k_quadratic: float = math.nan
    k_fitted: float = math.nan  # the linear k that carries the free flight to its first contact
    com_offset: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # TCP - CoM [m]
    release_velocity: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    first_contact: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    com_at_first_contact: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    rest_position: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    rest_compartment: int = -1
    segmentation: np.ndarray | None = None  # (H, W) pool object id + 1 per pixel, 0 the bin


@dataclass
class Attempt:
    color: np.ndarray  # (H, W, 3) uint8 heightmap colour before the grasp
    depth: np.ndarray  # (H, W) float32 heights above the bin floor before the grasp [m]
    target: np.ndarray  # (3,) target landing point [m]
    target_compartment: int
    release_angle: float  # rad, the cell's release elevation
    grasp: GraspDecision
    grasp_outcome: GraspOutcome | None  # None: the policy asked for an impossible grasp
    throw: ThrowDecision | None = None  # None: nothing was held
    throw_outcome: ThrowOutcome | None = None
    valid: bool = True  # False: the physics diverged; the attempt counts as nothing
    done: bool = False  # the bin session ends with this attempt
    landing_before: np.ndarray | None = None  # box-camera colour images around the throw
    landing_after: np.ndarray | None = None
    truth: SimTruth | None = None

    @property
    def grasp_success(self) -> bool:
        """The grasp held something (as measured; an invalid attempt counts as nothing)."""
        return self.grasp_outcome is not None and self.grasp_outcome.success

    @property
    def thrown(self) -> bool:
        return self.valid and self.grasp_success and self.throw_outcome is not None

    @property
    def throw_success(self) -> bool:
        return self.thrown and self.throw_outcome.success

    @property
    def mass(self) -> float:
        return self.grasp_outcome.mass if self.grasp_outcome is not None else 0.0

    @property
    def landing_error(self) -> float:
        return self.throw_outcome.landing_error if self.thrown else math.nan

    def throw_geometry(self) -> dict:
        """The release-to-target geometry the throw was planned with (PE-AD's inputs)."""
        t = self.throw_outcome
        return {"distance": t.release_distance, "height": t.release_height,
                "elevation": self.release_angle, "lever_offset": t.lever_offset,
                "lever_velocity": t.lever_velocity}

    def throw_observation(self) -> dict:
        """What the throw agent saw: the heightmaps before the grasp, the mass and the mask."""
        mask = self.grasp_outcome.mask if self.grasp_success else np.zeros(self.depth.shape, np.uint8)
        return {"color": self.color, "depth": self.depth[..., None], "target": self.target,
                "mass": np.array([self.mass], np.float32), "grasp_mask": mask}

    def describe(self, index: int) -> str:
        """One line a person can read: what was grasped, how it was thrown, where it landed."""
        head = f"attempt {index:2d}: "
        if not self.valid:
            return head + "aborted (simulation unstable): not counted"
        if not self.grasp_success:
            u, v = self.grasp.pixel
            angle = math.degrees(self.grasp_outcome.angle) % 180 if self.grasp_outcome else math.nan
            return head + f"grasp at pixel ({u}, {v}), {angle:.0f} deg missed"
        name = (self.truth.object_name if self.truth else "") or "an object"
        text = head + f"grasped {name} ({1000 * self.mass:.0f} g measured)"
        if not self.thrown:
            return text
        t = self.throw_outcome
        speed = f"{t.executed_speed:.2f} m/s" + (" (capped by the UR3's joint speeds)" if t.overspeed else "")
        if t.success:
            where = "in the target"
        elif t.landing_compartment >= 0:
            where = f"in compartment {t.landing_compartment}"
        else:  # seen outside every compartment, or not seen in the box at all
            where = "outside the box"
        error = f", {100 * t.landing_error:.1f} cm from the target" if math.isfinite(t.landing_error) else ""
        return (text + f", threw at {speed} toward compartment {self.target_compartment}: "
                f"landed {where}{error}")


# ----------------------------------------------------------------------------- running one
def grasp_outcome(result) -> GraspOutcome:
    return GraspOutcome(bool(result.success), float(result.mass), np.asarray(result.wrench),
                        np.asarray(result.wrench_tare), result.object_mask,
                        np.asarray(result.position), float(result.rotation_angle))


def throw_outcome(result, mass: float, release_angle: float, lever: dict | None = None) -> ThrowOutcome:
    """The cell's measurements of a throw (`ThrowResult`), with the labels they give; `lever`
    the held object's release the throw was planned with (`release_lever`)."""
    lever = lever or {}
    offset, velocity = (np.asarray(lever.get(k, NAN3), float) for k in ("lever_offset", "lever_velocity"))
    d, touchdown = result.landing, result.touchdown
    labels = throw_labels(result.executed_speed, result.release_position, release_angle, mass,
                          touchdown.position, result.target, lever_offset=offset, lever_velocity=velocity)
    return ThrowOutcome(
        executed_speed=float(result.executed_speed), overspeed=bool(result.overspeed),
        landing_detected=bool(d.detected), landing_pixel=np.asarray(d.pixel, float),
        landing_position=np.asarray(d.position, float), success=bool(result.success),
        landing_error=float(result.landing_error),
        landing_compartment=int(result.truth.get("detected_compartment", -1)), release_position=np.asarray(result.release_position),
        release_distance=float(result.release_distance), release_height=float(result.release_height),
        azimuth=float(result.azimuth), wrench_trace=np.asarray(result.wrench_trace),
        touchdown_detected=bool(touchdown.detected), touchdown_position=np.asarray(touchdown.position, float),
        range_error=float(labels.range_error), lateral_error=float(labels.lateral_error),
        hindsight_speed=float(labels.hindsight_speed),
        lever_offset=offset, lever_velocity=velocity)


def session_object_ids(sim) -> list[int]:
    """The pool index of each object of the current bin session."""
    names = [o.name for o in sim.object_pool]
    return [names.index(o.name) for o in sim.cell.objects]


def sim_truth(sim, grasp, throw, object_ids: list[int], segmentation: np.ndarray | None) -> SimTruth:
    """The ground truth of one attempt from the simulator's results."""
    held = grasp.truth.get("held_object", -1) if (grasp is not None and grasp.success) else -1
    truth = SimTruth()
    if segmentation is not None:
        # session object index -> pool object id + 1 (0 stays the bin), a 16-bit image
        lookup = np.asarray([i + 1 for i in object_ids] + [0], np.uint16)
        truth.segmentation = lookup[np.where(segmentation >= 0, segmentation, len(object_ids))]
    if held < 0:
        return truth
    obj = sim.cell.objects[held]
    truth.object_id = object_ids[held]
    truth.object_name = grasp.truth.get("object_name", "")
    truth.true_mass = float(grasp.truth["true_mass"])
    truth.k_linear, truth.k_quadratic = float(obj.aero.k_linear), float(obj.aero.k_quadratic)
    truth.com_offset = np.asarray(grasp.truth["grasp_offset_from_com"], float)
    if throw is not None:
        release = throw.truth.get("release", {})
        truth.k_fitted = fitted_linear_k(throw.truth, truth.true_mass)
        truth.release_velocity = np.asarray(release.get("velocity", NAN3), float)
        truth.first_contact = np.asarray(throw.truth.get("first_contact", NAN3), float)
        truth.com_at_first_contact = np.asarray(throw.truth.get("com_at_first_contact", NAN3), float)
        truth.rest_position = np.asarray(throw.truth.get("rest_position", NAN3), float)
        truth.rest_compartment = int(throw.truth.get("rest_compartment", -1))
    return truth


def run_attempt(env, policy, observation: dict, *, object_ids: list[int] | None = None,
                segmentation: np.ndarray | None = None) -> tuple[Attempt, dict, bool, bool]:
    """Ask `policy` for a grasp (and a throw when it holds something) and execute them.

    Returns the attempt, the observation after it, and the env's (terminated, truncated).
    `object_ids` are the session's objects as pool indices (default: looked up), for the
    simulator truth; `segmentation` is the truth's object image taken before the grasp.
    """
    base = env.unwrapped
    sim = base.sim
    target, compartment = base.target.copy(), base.target_compartment
    geometry = base.throw_geometry()
    decision = policy.choose_grasp(observation)
    decision = GraspDecision((int(decision.pixel[0]), int(decision.pixel[1])), int(decision.rotation))
    try:
        after, _, terminated, truncated, info = env.step(
            {"grasp_pixel": np.asarray(decision.pixel), "rotation": decision.rotation})
    except InvalidAction as exc:  # a policy asked for an impossible grasp: a failed one
        logger.warning("invalid grasp from the policy (%s); counted as a miss", exc)
        after, terminated, truncated, info = observation, False, False, {"invalid": False}
        grasp = None
    else:
        grasp = base.last_grasp
    valid = not info.get("invalid", False)
    throw, throw_decision, following = None, None, after
    if valid and grasp is not None and grasp.success:
        throw_obs = dict(after, grasp_mask=grasp.object_mask)
        held = grasp.truth.get("held_object", -1)
        if held >= 0:
            throw_obs[SIM_CALIBRATED_K] = calibrated_k(sim.cell.objects[held], sim.config)
        geometry = dict(geometry, **sim.release_lever(target, grasp.held_offset))
        throw_decision = policy.choose_throw(throw_obs, decision, geometry)
        throw_decision = ThrowDecision(float(throw_decision.speed), float(throw_decision.reference_speed),
                                       float(throw_decision.compensation_speed))
        following, _, terminated, truncated, info = env.step({"speed": [throw_decision.speed]})
        valid = not info.get("invalid", False)
        throw = base.last_throw if valid else None
    outcome = grasp_outcome(grasp) if grasp is not None else GraspOutcome(
        False, 0.0, np.zeros(6), np.zeros(6), np.zeros(observation["depth"].shape[:2], np.uint8),
        np.full(3, np.nan), float(rotation_angle(sim.config, decision.rotation)))
    attempt = Attempt(
        color=observation["color"], depth=np.asarray(observation["depth"])[..., 0], target=target,
        target_compartment=compartment, release_angle=float(geometry["elevation"]), grasp=decision,
        grasp_outcome=outcome, throw=throw_decision,
        throw_outcome=throw_outcome(throw, outcome.mass, float(geometry["elevation"]), geometry) if throw else None,
        valid=valid, done=bool(terminated or truncated or not valid),
        landing_before=throw.landing_before if throw is not None else None,
        landing_after=throw.landing_after if throw is not None else None,
        truth=sim_truth(sim, grasp, throw, object_ids if object_ids is not None else session_object_ids(sim),
                        segmentation))
    return attempt, following, bool(terminated), bool(truncated)
