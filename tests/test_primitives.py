"""Grasp, weigh, throw, land: the primitives behave like the physical cell they stand for."""

import time

import numpy as np
import pytest

from cgtl_lr.physics import GRAVITY, release_speed
from cgtl_lr.policies.scripted import HeuristicPolicy, principal_angle
from cgtl_lr.sim.calibration import fitted_linear_k
from cgtl_lr.sim.config import DragConfig
from cgtl_lr.sim.simulator import InvalidAction
from cgtl_lr.sim.stopwatch import Stopwatch

from conftest import isolated, object_pixels


def heuristic_grasp(sim, seed, tries=4):
    policy = HeuristicPolicy(seed=seed)
    for _ in range(tries):
        choice = policy.choose_grasp(sim.observe().height)
        result = sim.grasp(choice.pixel, choice.rotation)
        if result.success:
            return result
    return result


def grasped(obj, first_seed, **scene):
    """A bin with `obj` alone, already grasped (the first drop the heuristic can pick)."""
    for seed in range(first_seed, first_seed + 10):
        sim = isolated(obj, seed=seed, **scene)
        if heuristic_grasp(sim, seed).success:
            return sim
    raise AssertionError(f"no successful grasp of {obj.name} in 10 drops")


def test_heuristic_grasp_succeeds_on_an_isolated_box(seen_objects):
    block = seen_objects["wooden_block"]
    successes = 0
    for seed in range(20):
        sim = isolated(block, seed=seed)
        choice = HeuristicPolicy(seed=seed).choose_grasp(sim.observe().height)
        result = sim.grasp(choice.pixel, choice.rotation)
        successes += result.success
        if result.success:
            assert result.truth["object_name"] == "wooden_block"
    assert successes / 20 > 0.9


@pytest.fixture(scope="module")
def thrown(seen_objects):
    """Every seen object, alone in the bin, grasped by the heuristic and thrown once."""
    out = {}
    for i, (name, obj) in enumerate(sorted(seen_objects.items())):
        for seed in (i, i + 100, i + 200, i + 300):  # a new drop when a pose defeats the heuristic
            sim = isolated(obj, seed=seed)
            grasp = heuristic_grasp(sim, seed)
            if grasp.success:
                break
        assert grasp.success, f"no successful grasp of {name}"
        target = sim.compartment_target(i % 8)
        geo = sim.throw_geometry(target)  # 10 % over the drag-free speed (PE-AD at k = 0)
        speed = release_speed(geo["distance"], geo["height"], 1.0, 0.0, geo["elevation"])
        throw = sim.throw(target, 1.1 * speed, i % 8)
        out[name] = (sim, grasp, throw)
    return out


def test_measured_mass_within_3_g_for_every_seen_object(thrown):
    for name, (sim, grasp, _) in thrown.items():
        true = sim.cell.model.body_mass[sim.cell.object_body_ids[0]]
        assert abs(grasp.mass - true) < 0.003, f"{name}: {grasp.mass * 1000:.1f} g vs {true * 1000:.1f} g"
        # The tare carries the configured bias: the sensor is not ideal.
        gripper = sim.cell.model.body("gripper_base").id
        np.testing.assert_array_equal(sim.cell.model.opt.gravity, [0.0, 0.0, -GRAVITY])
        weight = sim.cell.model.body_subtreemass[gripper] * GRAVITY
        assert grasp.wrench_tare[2] == pytest.approx(weight + sim.config.sensor.force_bias[2], abs=0.05)


def test_fitted_linear_drag_spans_the_papers_range(thrown):
    ks = {}
    for name, (sim, _, throw) in thrown.items():
        ks[name] = fitted_linear_k(throw.truth, sim.cell.model.body_mass[sim.cell.object_body_ids[0]])
    values = np.array([k for k in ks.values() if np.isfinite(k)])
    assert len(values) >= 12, ks
    assert values.min() >= 0.01 and values.max() <= 0.11, ks  # paper: 0.01-0.1 N s/m
    assert values.min() < 0.02 and values.max() > 0.075, ks   # spans it
    assert 0.045 < np.median(values) < 0.075, ks              # mostly near 0.06
    # Not exactly linear: the fitted k exceeds the spec's linear part (quadratic share).
    for name, (sim, _, _) in thrown.items():
        if np.isfinite(ks[name]):
            assert ks[name] > sim.cell.objects[0].aero.k_linear * 0.9


def test_detected_landing_within_1_cm_of_physics(thrown):
    checked = 0
    for name, (sim, _, throw) in thrown.items():
        obj = sim.cell.objects[0]
        symmetric = np.linalg.norm(obj.center_of_mass) < 1e-3
        rest = throw.truth["rest_position"]
        if not (symmetric and throw.landing.detected and throw.truth["rest_compartment"] >= 0):
            continue
        error = np.linalg.norm(throw.landing.position[:2] - rest[:2])
        assert error < 0.01, f"{name}: detected {throw.landing.position} vs rest {rest}"
        assert throw.truth["detected_compartment"] == throw.truth["rest_compartment"]
        checked += 1
    assert checked >= 4


def test_throw_lands_shorter_with_drag(seen_objects):
    obj = seen_objects["hex_nut"]
    reach = {}
    for drag in (True, False):
        sim = grasped(obj, 3, drag=DragConfig(enabled=drag))
        target = sim.compartment_target(5)
        throw = sim.throw(target, 1.3, 5)
        landing = throw.truth["com_at_first_contact"]
        release = throw.truth["release"]["position"]
        reach[drag] = np.linalg.norm(landing[:2] - release[:2])
    assert reach[True] < reach[False] - 0.03  # drag matters: several centimetres


def test_off_centre_stick_grasp_changes_the_throw(seen_objects):
    rod = seen_objects["steel_rod"]
    landed = {}
    for offset_mm in (0, -45, 45):
        sim, _ = rod_held_off_centre(rod, offset_mm)
        target = sim.compartment_target(6)
        throw = sim.throw(target, 1.35, 6)
        landing = throw.truth["com_at_first_contact"]
        landed[offset_mm] = np.linalg.norm(landing[:2])  # distance from the robot base
    spread = max(landed.values()) - min(landed.values())
    assert abs(landed[45] - landed[0]) > 0.01 and abs(landed[-45] - landed[0]) > 0.01, landed
    # Gripping near one end throws the rod farther than gripping it at its centre of mass.
    assert max(landed[45], landed[-45]) > landed[0] + 0.01, landed
    assert spread > 0.02


def test_over_speed_throw_is_flagged_and_slowed(seen_objects):
    sim = grasped(seen_objects["tennis_ball"], 1)
    throw = sim.throw(sim.compartment_target(4), 3.5, 4)
    assert throw.overspeed
    assert throw.executed_speed == pytest.approx(throw.max_feasible_speed)
    assert 1.2 < throw.executed_speed < 3.5
    # The arm really moved no faster than the UR3 allows (tracking overshoot included).
    assert throw.truth["peak_joint_speed_ratio"] <= 1.05


def test_bad_actions_raise_clear_errors_and_leave_the_cell_usable(seen_objects):
    sim = isolated(seen_objects["wooden_block"], seed=2)
    before = sim.data.qpos.copy()
    for pixel, rotation, field in [((224, 10), 0, "grasp pixel"), ((-1, 5), 0, "grasp pixel"),
                                   ((10, 10), 18, "rotation index"), ((10, 10), -1, "rotation index"),
                                   ((float("nan"), 3), 0, "grasp pixel"), ((10, 10), 2.5, "rotation index")]:
        with pytest.raises(InvalidAction, match=field):
            sim.grasp(pixel, rotation)
    for speed in (float("nan"), -1.0, 0.0, "fast"):
        with pytest.raises(InvalidAction, match="release speed"):
            sim.throw(sim.compartment_target(0), speed)
    np.testing.assert_array_equal(sim.data.qpos, before)  # nothing moved
    assert heuristic_grasp(sim, 2).success  # and it still works


def test_grasp_mask_is_the_grasped_object(thrown):
    """The heightmap-difference mask (what a real cell computes) covers the lifted object."""
    ious = []
    for name, (sim, grasp, _) in thrown.items():
        truth = grasp.truth["segmentation_before"] == 0  # the only object, before the grasp
        mask = grasp.object_mask.astype(bool)
        ious.append((mask & truth).sum() / max(1, (mask | truth).sum()))
    assert np.median(ious) > 0.8, ious
    assert min(ious) > 0.4, ious


def test_contact_queries_match_a_contact_by_contact_scan(seen_objects):
    """The gripper and landing queries find exactly the contacts a plain scan finds; the
    held object is the one touching both finger pads."""
    sim = isolated(seen_objects["wooden_block"], seed=0)
    model, cell = sim.cell.model, sim.cell
    block = int(cell.object_body_ids[0])
    gripper = set(cell.gripper_body_ids.tolist())

    def scan():
        pairs = [(int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])) for g1, g2 in sim.data.contact.geom]
        mine = [(c, set(p)) for c, p in enumerate(pairs) if block in p]
        return [c for c, p in mine if p & gripper], [c for c, p in mine if not p & gripper], pairs

    sim.dynamics.set_sleep(0, allowed=False)  # asleep, its contacts with the bench are not listed
    sim.dynamics.hold(sim.dynamics.arm_q_target, 0.01)
    on_gripper, elsewhere, _ = scan()
    assert not on_gripper and elsewhere  # in the bin: on the bench, not in the hand
    assert sim.contacts.gripper_query(0).indices(sim.data).tolist() == on_gripper
    assert sim.contacts.apart_from_gripper_query(0).indices(sim.data).tolist() == elsewhere
    assert sim.contacts.held_object(sim.data) == -1
    timing = dict(sim.timing)
    assert heuristic_grasp(sim, 0).success
    assert all(sim.timing[k] > timing[k] for k in ("physics", "render", "planning"))
    on_gripper, elsewhere, pairs = scan()
    assert on_gripper and sim.contacts.gripper_query(0).any(sim.data)
    assert sim.contacts.gripper_query(0).indices(sim.data).tolist() == on_gripper
    assert sim.contacts.apart_from_gripper_query(0).indices(sim.data).tolist() == elsewhere
    for finger in cell.finger_body_ids:
        assert any({int(finger), block} == set(p) for p in pairs)
    assert sim.contacts.held_object(sim.data) == 0


def test_stopwatch_counts_a_stage_even_when_its_block_raises():
    watch = Stopwatch()
    with pytest.raises(ZeroDivisionError):
        with watch("render"):
            time.sleep(0.01)
            1 / 0
    assert watch.totals["render"] >= 0.01
    assert watch.totals["physics"] == watch.totals["planning"] == 0.0


def rod_held_off_centre(rod, offset_mm: int):
    """The steel rod, alone in the bin, grasped `offset_mm` along its axis from its middle.
    The drop of seed 0: there both off-centre grasps hold with the noslip solver on (at seed 7,
    the drop of before, the +45 mm grasp rolls the rod out of the closing fingers)."""
    sim = isolated(rod, seed=0)
    xs, ys = object_pixels(sim)
    axis = principal_angle(ys, xs)
    shift = offset_mm / 1000 / sim.renderer.heightmap_geometry.resolution
    pixel = np.round(np.array([xs.mean(), ys.mean()]) + shift * np.array([np.cos(axis), -np.sin(axis)])).astype(int)
    grasp = sim.grasp(pixel, int(np.round(((axis + np.pi / 2) % np.pi) / (np.pi / 18))) % 18)
    assert grasp.success, offset_mm
    return sim, grasp


@pytest.mark.parametrize("offset_mm", [-45, 45])
def test_an_off_centre_grasp_is_weighed_and_its_release_predicted(seen_objects, offset_mm):
    """The wrist's torque gives where the rod's centre is held (the heightmap alone cannot:
    its mask merges touching neighbours), and the gripper's turn during the throw moves and
    speeds up that centre as `release_lever` says (cgtl_lr/physics/lever.py)."""
    sim, grasp = rod_held_off_centre(seen_objects["steel_rod"], offset_mm)
    truth = -np.asarray(grasp.truth["grasp_offset_from_com"])  # the centre minus the TCP
    assert np.linalg.norm(truth[:2]) > 0.03
    assert np.linalg.norm(grasp.held_offset[:2] - truth[:2]) < 0.003, (grasp.held_offset, truth)
    target = sim.compartment_target(6)
    lever = sim.release_lever(target, grasp.held_offset)
    throw = sim.throw(target, 1.35, 6)
    az, s, e = throw.azimuth, throw.executed_speed, sim.throw_geometry(target)["elevation"]
    frame = np.column_stack([[np.cos(az), np.sin(az), 0], [-np.sin(az), np.cos(az), 0], [0, 0, 1]])
    released = frame.T @ throw.truth["release"]["velocity"]
    tool = s * np.array([np.cos(e), 0.0, np.sin(e)])
    predicted = tool + s * lever["lever_velocity"]
    assert np.linalg.norm(released - tool) > 0.08  # the lever matters ...
    assert np.linalg.norm(released - predicted) < 0.3 * np.linalg.norm(released - tool)  # ... and is predicted
    assert abs(lever["lever_offset"][0]) > 0.02  # the centre leaves ahead of r or behind it



def test_holding_the_centre_forward_turns_the_wrist_so_that_either_end_grasp_throws_farther(seen_objects):
    """`throw.centre_forward`: of the two wrist turns at p0, the one that holds the measured
    centre ahead of the tool point. Grasped 45 mm either side of its middle, the rod leaves
    with its centre ahead of r ("always") and lands farther than with the turn that holds it
    behind; the nearer turn ("never") holds one of the two grasps behind. "beyond_reach" (the
    default) turns only for a target a drag-free throw with the nearer turn cannot reach."""
    rod = seen_objects["steel_rod"]
    ahead, landed = {}, {}
    for mode in ("never", "always"):
        for offset_mm in (-45, 45):
            sim, grasp = rod_held_off_centre(rod, offset_mm)
            sim.config.throw.centre_forward = mode
            target = sim.compartment_target(6)
            ahead[mode, offset_mm] = sim.release_lever(target, grasp.held_offset)["lever_offset"][0]
            landed[mode, offset_mm] = np.linalg.norm(sim.throw(target, 1.35, 6).truth["com_at_first_contact"][:2])
    assert min(ahead["always", -45], ahead["always", 45]) > 0.02, ahead
    assert min(ahead["never", -45], ahead["never", 45]) < -0.02, ahead  # the nearer turn holds one behind
    behind = min((-45, 45), key=lambda mm: ahead["never", mm])
    assert landed["always", behind] > landed["never", behind] + 0.03, landed
    other = 45 if behind == -45 else -45
    assert landed["always", other] == pytest.approx(landed["never", other], abs=0.005), landed  # the same turn
    sim, grasp = rod_held_off_centre(rod, behind)
    assert sim.config.throw.centre_forward == "beyond_reach"
    near, far = sim.compartment_target(6), sim.compartment_target(6) + np.array([0.0, 0.45, 0.0])
    assert sim.release_lever(near, grasp.held_offset)["lever_offset"][0] == pytest.approx(ahead["never", behind])
    assert sim.release_lever(far, grasp.held_offset)["lever_offset"][0] > 0.02  # out of the nearer turn's reach


def test_the_fingers_let_go_while_the_tool_still_cruises(seen_objects):
    """The cell's release: the fingers start to open `release_lead` before r and the tool
    brakes `cruise_past_release` past it, so the pads clear the object about at r, before the
    braking, and it leaves at the tool's speed. The old release (opening at r, braking at once)
    let go past r while braking, and the object left slower."""
    from cgtl_lr.sim.config import ThrowConfig

    new = ThrowConfig()
    old = ThrowConfig(release_lead=0.0, cruise_past_release=0.0, follow_through=0.06)
    left, ratio = {}, {}
    for name, throw_config in (("old", old), ("new", new)):
        sim = grasped(seen_objects["wooden_block"], 1, throw=throw_config)
        throw = sim.throw(sim.compartment_target(5), 1.3, 5)
        release = throw.truth["release"]
        elevation = np.deg2rad(throw_config.elevation_deg)
        u = np.array([np.cos(elevation) * np.cos(throw.azimuth), np.cos(elevation) * np.sin(throw.azimuth),
                      np.sin(elevation)])
        left[name] = float((release["tcp"] - throw.release_position) @ u)  # m past r when it let go
        ratio[name] = float(np.linalg.norm(release["velocity"]) / throw.executed_speed)
    assert new.release_lead > 0.0 and new.cruise_past_release > 0.0
    assert left["old"] > 0.002, left  # past r: the arm was braking
    assert abs(left["new"]) < 0.005 and left["new"] < new.cruise_past_release, left
    assert abs(ratio["new"] - 1.0) < abs(ratio["old"] - 1.0), ratio
