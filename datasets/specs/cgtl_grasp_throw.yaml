# The CGTL grasp-throw dataset contract (LeRobotDataset v3.0).
#
# One episode = one bin session (until the bin is empty or max_attempts); one frame = one
# grasp-throw attempt. cgtl_lr records it in simulation, `cgtl-dataset validate` checks any
# dataset against it (a real robot's too), and every learner in cgtl_lr trains from it.
#
# Each feature: dtype and shape as LeRobot stores them, unit (SI; one per element where
# they differ), meaning, and
#   source:   robot  - a real cell measures it; required in every dataset
#             sim    - simulator ground truth; optional (a real robot's dataset leaves it out)
#   nan_when: the documented condition under which the value is NaN (anything else is NaN
#             only by mistake, and validate reports it)
#   nan_unless: the boolean feature that must be false wherever the value is NaN (null: NaN
#             may occur, no single flag tells when); features without nan_when are never NaN
# Images and masks are lossless PNG (dtype image) or video (dtype video: colour as H.264,
# depth with LeRobot's depth encoding, HEVC lossless 12-bit). Large arrays are never plain
# numeric features: LeRobot keeps per-element statistics of those.
# Positions are in the robot base frame (UR3 base at the origin, z up). Images are
# 224 x 224 (the paper's heightmaps); the landing camera looks straight down on the box.
name: cgtl_grasp_throw
version: 1
fps: 1  # frames are attempts, not time samples; timestamp = attempt index
robot_type: ur3
task: Grasp an object from the bin and throw it into the target compartment of the box.
features:
  observation.images.color:
    dtype: video
    shape: [224, 224, 3]
    unit: rgb
    source: robot
    description: Colour heightmap of the bin, top-down orthographic, before the grasp.
  observation.images.depth:
    dtype: video
    depth: true
    shape: [224, 224, 1]
    unit: m
    source: robot
    description: Depth heightmap of the bin, metric height above the bin floor, before the grasp (LeRobot depth encoding, lossless 12-bit over 0-0.3 m).
  observation.images.landing_before:
    dtype: video
    shape: [224, 224, 3]
    unit: rgb
    source: robot
    description: Box camera image just before the throw (the previous one when no throw happened).
  observation.images.landing_after:
    dtype: video
    shape: [224, 224, 3]
    unit: rgb
    source: robot
    description: Box camera image after the thrown object came to rest.
  observation.wrench:
    dtype: float32
    shape: [6]
    names: [fx, fy, fz, tx, ty, tz]
    unit: [N, N, N, N m, N m, N m]
    source: robot
    description: Wrist F/T reading after the grasp and lift (tool pointing down, sensor z along the tool), arm at rest.
  observation.wrench_tare:
    dtype: float32
    shape: [6]
    names: [fx, fy, fz, tx, ty, tz]
    unit: [N, N, N, N m, N m, N m]
    source: robot
    description: Wrist F/T reading just before the grasp, same pose class (the tare F_z0 of Eq. 7).
  observation.mass:
    dtype: float32
    shape: [1]
    unit: kg
    source: robot
    description: Measured mass m = (F_z - F_z0) / g (paper Eq. 7).
  observation.target:
    dtype: float32
    shape: [3]
    names: [x, y, z]
    unit: [m, m, m]
    source: robot
    description: Target landing position p (centre of the target compartment's floor).
  observation.grasp_mask:
    dtype: image
    shape: [224, 224, 1]
    unit: "1"
    source: robot
    description: Grasped object's pixels (1) from the heightmap difference before and after the grasp, all 0 when nothing was lifted (16-bit PNG).
  observation.throw_wrench:
    dtype: float32
    shape: [384]
    unit: N and N m (fx, fy, fz in N; tx, ty, tz in N m)
    source: robot
    nan_when: no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    description: Wrist F/T sampled uniformly over the throw motion, 64 samples of (fx, fy, fz, tx, ty, tz), flattened sample-major (reshape to 64 x 6), for force-aware methods.
  action:
    dtype: float32
    shape: [4]
    names: [grasp_u, grasp_v, rotation_index, release_speed]
    unit: [px, px, "1", m/s]
    source: robot
    nan_when: release_speed is NaN when no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    description: Grasp pixel (u = column, v = row), rotation index i (phi = i * 10 deg, fingers closing along phi), and the release speed ||v|| = v_r + v_c (Eq. 9).
  action.reference_speed:
    dtype: float32
    shape: [1]
    unit: m/s
    source: robot
    nan_when: no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    description: Throw reference velocity v_r (ideal projectile, LTR, or the policy's own reference).
  action.compensation_speed:
    dtype: float32
    shape: [1]
    unit: m/s
    source: robot
    nan_when: no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    description: Throw compensation velocity v_c (0 for methods without one).
  landing.pixel:
    dtype: float32
    shape: [2]
    names: [u, v]
    unit: [px, px]
    source: robot
    nan_when: landing.detected is false
    nan_unless: landing.detected  # NaN allowed only where this is false
    description: Landing pixel in the box camera from the image difference (centroid of the change).
  landing.position:
    dtype: float32
    shape: [3]
    names: [x, y, z]
    unit: [m, m, m]
    source: robot
    nan_when: landing.detected is false
    nan_unless: landing.detected  # NaN allowed only where this is false
    description: Landing position deprojected from the landing pixel and the box camera depth.
  landing.detected:
    dtype: bool
    shape: [1]
    unit: "1"
    source: robot
    description: The image difference found the landed object.
  landing.touchdown_position:
    dtype: float32
    shape: [3]
    names: [x, y, z]
    unit: [m, m, m]
    source: robot
    nan_when: landing.touchdown_detected is false
    nan_unless: landing.touchdown_detected  # NaN allowed only where this is false
    description: Where the thrown object first arrived at the box (its centre), from a burst of box-camera depth frames during the descent - the end of its free flight, before it bounced or slid to landing.position.
  landing.touchdown_detected:
    dtype: bool
    shape: [1]
    unit: "1"
    source: robot
    description: The box camera's burst followed the object's free flight to its touch-down.
  grasp.success:
    dtype: bool
    shape: [1]
    unit: "1"
    source: robot
    description: The fingers stopped on something and the wrist weighed it after the lift.
  throw.success:
    dtype: bool
    shape: [1]
    unit: "1"
    source: robot
    description: The detected landing lies in the target compartment.
  next.reward:
    dtype: float32
    shape: [1]
    unit: "1"
    source: robot
    description: Grasp agent's reward r_g = r_0 + r_t on a successful grasp, else 0 (Eq. 14; see complementary_info.throw_reward).
  next.done:
    dtype: bool
    shape: [1]
    unit: "1"
    source: robot
    description: Last attempt of the bin session.
  complementary_info.throw_reward:
    dtype: float32
    shape: [1]
    unit: "1"
    source: robot
    description: Throw agent's reward r_t, the throw performance exp(-d / sigma) from the landing distance d of Eq. 15 (0 when no throw or no landing was seen).
  complementary_info.landing_error:
    dtype: float32
    shape: [1]
    unit: m
    source: robot
    nan_when: no landing was detected
    nan_unless: landing.detected  # NaN allowed only where this is false
    description: Horizontal distance d between detected landing and target (Eq. 15).
  complementary_info.valid:
    dtype: bool
    shape: [1]
    unit: "1"
    source: robot
    description: False when the attempt was aborted (simulation unstable, robot fault); such an attempt counts as neither success nor failure.
  complementary_info.thrown:
    dtype: bool
    shape: [1]
    unit: "1"
    source: robot
    description: A throw was executed (the grasp succeeded).
  complementary_info.overspeed:
    dtype: bool
    shape: [1]
    unit: "1"
    source: robot
    description: The requested release speed exceeded what the UR3's joint speed limits allow; the throw ran at the largest feasible speed.
  complementary_info.executed_speed:
    dtype: float32
    shape: [1]
    unit: m/s
    source: robot
    nan_when: no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    description: Release speed the arm actually executed.
  complementary_info.release_position:
    dtype: float32
    shape: [3]
    unit: [m, m, m]
    source: robot
    nan_when: no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    description: Release point r (Eqs. 1-3).
  complementary_info.release_distance:
    dtype: float32
    shape: [1]
    unit: m
    source: robot
    nan_when: no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    description: Horizontal distance from r to the target (the x of Eqs. 5-6).
  complementary_info.release_height:
    dtype: float32
    shape: [1]
    unit: m
    source: robot
    nan_when: no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    description: Target height relative to r (the y of Eqs. 5-6; negative below).
  complementary_info.lever_offset:
    dtype: float32
    shape: [3]
    unit: [m, m, m]
    source: robot
    optional: true  # datasets recorded before 2026-12-22 lack it (their throws: from the tool point)
    nan_when: no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    names: [forward, left, up]
    description: Where the held object's centre left, relative to r, in the throw frame (its offset from the TCP weighed by the wrist's torque, turned as the gripper turns; cgtl_lr/physics/lever.py).
  complementary_info.lever_velocity:
    dtype: float32
    shape: [3]
    unit: ["1", "1", "1"]
    source: robot
    optional: true  # datasets recorded before 2026-12-22 lack it
    nan_when: no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    names: [forward, left, up]
    description: The held object's centre's release velocity per unit release speed, less the throw line's direction (the gripper's turn at the release times the lever), throw frame.
  complementary_info.release_angle:
    dtype: float32
    shape: [1]
    unit: rad
    source: robot
    description: Release direction above the horizontal (alpha of Eqs. 5-6).
  complementary_info.azimuth:
    dtype: float32
    shape: [1]
    unit: rad
    source: robot
    nan_when: no throw happened
    nan_unless: complementary_info.thrown  # NaN allowed only where this is false
    description: Throw azimuth alpha toward the target (Eq. 1).
  complementary_info.target_compartment:
    dtype: int64
    shape: [1]
    unit: "1"
    source: robot
    description: Index of the target compartment (row-major, 0..7).
  complementary_info.grasp_position:
    dtype: float32
    shape: [3]
    unit: [m, m, m]
    source: robot
    nan_when: the attempt is invalid (aborted before the grasp was planned)
    nan_unless: complementary_info.valid  # NaN allowed only where this is false
    description: TCP position of the grasp (from the pixel and the heightmap).
  complementary_info.grasp_angle:
    dtype: float32
    shape: [1]
    unit: rad
    source: robot
    description: Finger closing direction phi in the world xy plane.
  complementary_info.range_error:
    dtype: float32
    shape: [1]
    unit: m
    source: robot
    nan_when: no touch-down was seen, or no drag coefficient explains it
    nan_unless: null  # NaN allowed (no single flag says when)
    description: Signed range error along the throw - where the flight PE-AD fits to the touch-down (its k-bar) crosses the target's height, minus the target's distance (+ beyond the target, - short).
  complementary_info.lateral_error:
    dtype: float32
    shape: [1]
    unit: m
    source: robot
    nan_when: landing.touchdown_detected is false
    nan_unless: landing.touchdown_detected  # NaN allowed only where this is false
    description: Touch-down's horizontal offset from the throw line (release point to target), + to the left seen from the release point.
  complementary_info.hindsight_speed:
    dtype: float32
    shape: [1]
    unit: m/s
    source: robot
    nan_when: no touch-down was seen, or no drag coefficient explains it
    nan_unless: null  # NaN allowed (no single flag says when)
    description: The release speed that would have reached the target given the throw's own k-bar (PE-AD from the touch-down; a touch-down farther than drag-free counts as k = 0).
  sim.object_id:
    dtype: int64
    shape: [1]
    unit: "1"
    source: sim
    description: Grasped object's index in meta/cgtl_objects.json (-1 when nothing was grasped).
  sim.true_mass:
    dtype: float32
    shape: [1]
    unit: kg
    source: sim
    nan_when: nothing was grasped
    nan_unless: grasp.success  # NaN allowed only where this is false
    description: Grasped object's true mass.
  sim.k_linear:
    dtype: float32
    shape: [1]
    unit: N s/m
    source: sim
    nan_when: nothing was grasped
    nan_unless: grasp.success  # NaN allowed only where this is false
    description: Linear drag coefficient of the object's spec (F = -(k_lin + k_quad |v|) v).
  sim.k_quadratic:
    dtype: float32
    shape: [1]
    unit: N s^2/m^2
    source: sim
    nan_when: nothing was grasped
    nan_unless: grasp.success  # NaN allowed only where this is false
    description: Quadratic drag coefficient of the object's spec.
  sim.k_fitted:
    dtype: float32
    shape: [1]
    unit: N s/m
    source: sim
    nan_when: no clean free flight (no throw, no touch-down, or fingers touched it again)
    nan_unless: null  # NaN allowed (no single flag says when)
    description: Linear PE-AD k that carries the released centre of mass to its first contact.
  sim.com_offset:
    dtype: float32
    shape: [3]
    unit: [m, m, m]
    source: sim
    nan_when: nothing was grasped
    nan_unless: grasp.success  # NaN allowed only where this is false
    description: TCP minus the grasped object's centre of mass after the lift, world frame.
  sim.release_velocity:
    dtype: float32
    shape: [3]
    unit: [m/s, m/s, m/s]
    source: sim
    nan_when: no release was observed
    nan_unless: null  # NaN allowed (no single flag says when)
    description: Object centre-of-mass velocity when it left the fingers.
  sim.first_contact:
    dtype: float32
    shape: [3]
    unit: [m, m, m]
    source: sim
    nan_when: no throw or no touch-down
    nan_unless: null  # NaN allowed (no single flag says when)
    description: Physics point of the thrown object's first contact after the release.
  sim.com_at_first_contact:
    dtype: float32
    shape: [3]
    unit: [m, m, m]
    source: sim
    nan_when: no throw or no touch-down
    nan_unless: null  # NaN allowed (no single flag says when)
    description: Thrown object's centre of mass at its first contact after the release (what landing.touchdown_position measures).
  sim.rest_position:
    dtype: float32
    shape: [3]
    unit: [m, m, m]
    source: sim
    nan_when: no throw happened, or the object slipped out of the fingers before the throw
    nan_unless: null  # NaN allowed (no single flag says when)
    description: Thrown object's centre of mass at rest.
  sim.rest_compartment:
    dtype: int64
    shape: [1]
    unit: "1"
    source: sim
    description: Compartment the thrown object rests in (-1 outside the box or no throw).
  sim.segmentation:
    dtype: image
    shape: [224, 224, 1]
    unit: "1"
    source: sim
    description: Object seen at each heightmap pixel before the grasp, as its id + 1 (ids in meta/cgtl_objects.json; 0 = the bin), 16-bit PNG.
