"""`cgtl-dataset validate`: a good dataset passes; each kind of breakage is named."""

import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from cgtl_lr.datasets.validate import validate_dataset
from cgtl_lr.scripts.dataset import main as dataset_cli


@pytest.fixture
def broken(tiny_dataset, tmp_path):
    """A copy of the recorded dataset and a function editing its meta/info.json."""
    root = tmp_path / "copy"
    shutil.copytree(tiny_dataset[0], root)
    info_path = root / "meta" / "info.json"

    def edit(change):
        info = json.loads(info_path.read_text())
        change(info["features"])
        info_path.write_text(json.dumps(info))

    return root, edit


def test_good_dataset_passes(tiny_dataset, capsys):
    root = tiny_dataset[0]
    assert validate_dataset(root) == []
    assert dataset_cli(["validate", "--repo-id", "local/tiny", "--root", str(root)]) == 0
    assert "valid" in capsys.readouterr().out


def test_missing_feature(broken, capsys):
    root, edit = broken
    edit(lambda f: f.pop("observation.mass"))
    problems = validate_dataset(root)
    assert [p.feature for p in problems] == ["observation.mass"]
    assert problems[0].found == "missing" and "unit kg" in problems[0].expected
    assert dataset_cli(["validate", "--repo-id", "local/tiny", "--root", str(root)]) == 1
    assert "observation.mass: expected dtype float32, shape [1], unit kg; found missing" in capsys.readouterr().out


def test_wrong_shape_and_dtype(broken):
    root, edit = broken

    def change(f):
        f["observation.target"]["shape"] = [2]
        f["observation.wrench"]["dtype"] = "int64"
    edit(change)
    found = {p.feature: p for p in validate_dataset(root, check_data=False)}
    assert found["observation.target"].expected == "shape [3]" and found["observation.target"].found == "shape [2]"
    assert found["observation.wrench"].found == "dtype int64"


def test_missing_and_wrong_units(broken):
    root, edit = broken

    def change(f):
        f["observation.mass"].pop("unit")
        f["observation.target"]["unit"] = ["mm", "mm", "mm"]
    edit(change)
    found = {p.feature: p for p in validate_dataset(root, check_data=False)}
    assert found["observation.mass"].found == "no unit"
    assert found["observation.target"].expected == "unit m, m, m"
    assert found["observation.target"].found == "unit mm, mm, mm"


def test_nan_values_where_the_contract_forbids_them(broken):
    root, _ = broken
    path = sorted((root / "data").rglob("*.parquet"))[0]
    table = pq.read_table(path)
    mass = table.column("observation.mass").to_numpy().copy()
    mass[0] = np.nan
    table = table.set_column(table.schema.get_field_index("observation.mass"), "observation.mass",
                             pa.array(mass, pa.float32()))
    pq.write_table(table, path)
    problems = validate_dataset(root)
    assert len(problems) == 1
    assert problems[0].feature == "observation.mass" and problems[0].found.startswith("NaN in 1 of")


def test_a_real_robots_dataset_without_sim_truth_is_valid(broken):
    root, edit = broken
    edit(lambda f: [f.pop(k) for k in [k for k in f if k.startswith("sim.")]])
    assert validate_dataset(root, check_data=False) == []


def test_not_a_dataset(tmp_path):
    problems = validate_dataset(tmp_path)
    assert problems[0].feature == "meta/info.json"
