"""The cell: clutter settles in the bin, heightmaps are metric, the box is out of reach."""

import mujoco
import numpy as np
import pytest

from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.simulator import GraspThrowSimulator


def true_top_height(model, data, geom: int) -> float:
    """Highest world z of a geom, from its pose and size (independent of rendering)."""
    c = data.geom_xpos[geom]
    r = data.geom_xmat[geom].reshape(3, 3)
    size = model.geom_size[geom]
    t = model.geom_type[geom]
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return float(c[2] + np.abs(r[2]) @ size)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(c[2] + size[0])
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return float(c[2] + abs(r[2, 2]) * size[1] + size[0])
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return float(c[2] + abs(r[2, 2]) * size[1] + size[0] * np.sqrt(max(0.0, 1 - r[2, 2] ** 2)))
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return float(c[2] + np.sqrt(np.sum((r[2] * size) ** 2)))
    raise AssertionError(f"unexpected geom type {t}")


@pytest.fixture(scope="module")
def cluttered():
    sim = GraspThrowSimulator(SceneConfig(num_objects=8))
    sim.reset(seed=4)
    return sim


def test_dropped_objects_come_to_rest_inside_the_bin(cluttered):
    sim = cluttered
    assert sim.in_bin.sum() >= 7  # a dropped object may bounce out now and then, not most
    speeds = np.linalg.norm(sim.data.cvel[sim.cell.object_body_ids, 3:], axis=1)
    assert speeds.max() < 0.02  # at rest (a cylinder may still roll a little on the floor)
    inside = sim.object_positions()[sim.in_bin]
    assert np.all(np.abs(inside[:, :2] - sim.cell.bin_center) < sim.cell.bin_half)


def test_heightmap_is_metric_height_above_the_bin_floor(cluttered):
    sim = cluttered
    hm = sim.observe(with_segmentation=True)
    assert hm.color.shape == (224, 224, 3) and hm.color.dtype == np.uint8
    assert hm.height.shape == (224, 224) and hm.height.dtype == np.float32
    model, data = sim.cell.model, sim.data
    checked = 0
    for i, (start, end) in enumerate(sim.cell.object_geom_ranges):
        visible = hm.segmentation == i
        if visible.sum() < 20 or not sim.in_bin[i]:
            continue
        # Only objects whose highest point is in view (not tucked under a neighbour).
        top = max(true_top_height(model, data, g) for g in range(start, end))
        measured = float(hm.height[visible].max())
        if measured < top - 0.01:
            continue
        assert measured == pytest.approx(top, abs=0.002), sim.cell.objects[i].name
        checked += 1
    assert checked >= 5
    floor = hm.segmentation < 0
    assert np.abs(hm.height[floor]).max() < 0.001  # empty bin floor reads zero


def test_heightmap_pixels_map_to_the_bin(cluttered):
    geo = cluttered.renderer.heightmap_geometry
    np.testing.assert_allclose(geo.pixel_to_world(-0.5, -0.5), [0.16, 0.14], atol=1e-9)
    np.testing.assert_allclose(geo.world_to_pixel(geo.pixel_to_world(10, 200)), [10, 200], atol=1e-9)


def test_box_has_eight_compartments_outside_the_reach(cluttered):
    box = cluttered.cell.box
    assert box.num_compartments == 8
    centres = np.array([box.compartment_center(i) for i in range(8)])
    # The UR3 reaches 0.5 m from its base axis; even the box's nearest wall is beyond it.
    near_edge = np.linalg.norm(centres[:, :2], axis=1).min() - box.compartment_size / 2
    assert near_edge > 0.5
    for i, c in enumerate(centres):
        assert box.compartment_of(c[:2]) == i
    assert box.compartment_of(centres[0, :2] + [0, -0.2]) == -1


def test_the_noslip_solver_is_on_by_default_and_its_passes_reach_the_model():
    from cgtl_lr.sim.cell import build_cell
    from cgtl_lr.sim.objects import load_object_set

    objects = load_object_set("seen")[:1]
    assert build_cell(SceneConfig(num_objects=1), objects, np.random.default_rng(0)).model.opt.noslip_iterations == 5
    for passes in (0, 3):
        cell = build_cell(SceneConfig(num_objects=1, noslip_iterations=passes), objects, np.random.default_rng(0))
        assert cell.model.opt.noslip_iterations == passes
