"""Object spec files: the shipped sets, validation that names the field, user-added objects."""

import json

import numpy as np
import pytest

from cgtl_lr.sim.cell import build_cell
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.objects import ObjectSpecError, load_object_set, load_object_spec, parse_object_spec


def test_seen_set_has_two_families_and_the_papers_mass_range(seen_objects):
    objs = list(seen_objects.values())
    assert len(objs) >= 12
    families = {o.family for o in objs}
    assert families == {"metal", "daily"}
    masses = np.array([o.mass for o in objs])
    assert masses.min() >= 0.010 and masses.max() <= 0.200
    assert masses.min() < 0.015 and masses.max() > 0.150  # spans the range, not a corner of it
    assert sum(o.family == "metal" for o in objs) >= 5 and sum(o.family == "daily" for o in objs) >= 5


def test_unseen_set_is_disjoint_from_seen(seen_objects, unseen_objects):
    assert len(unseen_objects) >= 6
    assert not set(seen_objects) & set(unseen_objects)
    assert all(0.010 <= o.mass <= 0.200 for o in unseen_objects.values())


def test_some_objects_have_their_centre_of_mass_off_centre(seen_objects):
    offsets = {n: np.linalg.norm(o.center_of_mass) for n, o in seen_objects.items()}
    assert offsets["mallet"] > 0.03 and offsets["marker"] > 0.015
    assert offsets["steel_rod"] < 1e-9


def test_compiled_body_mass_equals_spec_mass(seen_objects):
    objs = list(seen_objects.values())
    cell = build_cell(SceneConfig(num_objects=len(objs)), objs, np.random.default_rng(0))
    for obj, body in zip(objs, cell.object_body_ids):
        assert cell.model.body_mass[body] == pytest.approx(obj.mass, rel=1e-6)
        np.testing.assert_allclose(cell.model.body_ipos[body], obj.center_of_mass, atol=1e-6)


GOOD = {"name": "test_puck", "family": "daily",
        "parts": [{"shape": "cylinder", "radius": 0.02, "length": 0.02, "density": 900,
                   "color": [0.2, 0.2, 0.2]}],
        "friction": 0.7, "aero": {"k_linear": 0.03, "k_quadratic": 0.004}}


@pytest.mark.parametrize("mutate, field", [
    (lambda s: s["parts"][0].update(density=-3), "parts[0].density"),
    (lambda s: s["parts"][0].pop("radius"), "parts[0].radius"),
    (lambda s: s["parts"][0].update(shape="cone"), "parts[0].shape"),
    (lambda s: s["parts"][0].update(color=[2, 0, 0]), "parts[0].color[0]"),
    (lambda s: s.update(family="food"), "family"),
    (lambda s: s.update(friction="high"), "friction"),
    (lambda s: s["aero"].update(k_linear=-0.1), "aero.k_linear"),
    (lambda s: s["aero"].update(drag=1), "aero.drag"),
    (lambda s: s.update(parts=[]), "parts"),
    (lambda s: s.update(colour=[1, 1, 1]), "colour"),
    (lambda s: s["parts"][0].update(pos=[0, 0]), "parts[0].pos"),
])
def test_bad_spec_names_the_field(mutate, field):
    spec = json.loads(json.dumps(GOOD))
    mutate(spec)
    with pytest.raises(ObjectSpecError) as err:
        parse_object_spec(spec, "puck.yaml")
    assert f"puck.yaml: {field}:" in str(err.value)
    assert "expected" in str(err.value)


def test_mass_out_of_range_is_rejected():
    spec = json.loads(json.dumps(GOOD))
    spec["parts"][0]["density"] = 20000  # 0.5 kg puck
    with pytest.raises(ObjectSpecError, match="total mass"):
        parse_object_spec(spec, "heavy.yaml")


def test_user_adds_an_object_with_one_file(tmp_path):
    (tmp_path / "puck.json").write_text(json.dumps(GOOD))
    (tmp_path / "block.yaml").write_text(
        "name: user_block\nfamily: other\nparts:\n  - {shape: box, size: [0.03, 0.03, 0.03], density: 600}\n")
    objs = load_object_set(tmp_path)
    assert [o.name for o in objs] == ["test_puck", "user_block"]
    assert objs[1].mass == pytest.approx(0.03**3 * 600)
    assert objs[1].aero.k_linear == pytest.approx(0.04)  # documented default


def test_unreadable_and_invalid_files_say_so(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ObjectSpecError, match="broken.yaml: not valid YAML"):
        load_object_spec(bad)
    with pytest.raises(ObjectSpecError, match="scene.objects"):
        load_object_set("no_such_set")
