"""Bad input to the commands: every error one line naming the flag, file or field, no traceback."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cgtl_lr.evaluation.runner import EvalConfig
from cgtl_lr.evaluation.splits import BoxRegion, make_split
from cgtl_lr.scripts.flags import FlagError, expected, parse_flags
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.objects import MAX_OBJECT_SIZE, ObjectSpecError, load_object_set, parse_object_spec

from cli import REPO_ROOT, assert_one_line_error, run_cli

# --- 1. an object larger than the bin ------------------------------------------------------------

BIG_SPHERE = {"name": "beach_ball", "family": "other",  # 0.5 m across, 33 g: each part is small
              "parts": [{"shape": "sphere", "radius": 0.25, "density": 0.5}]}
DUMBBELL = {"name": "dumbbell", "family": "metal",  # two 2 cm cubes 0.5 m apart
            "parts": [{"shape": "box", "size": [0.02, 0.02, 0.02], "pos": [x, 0, 0], "density": 2700}
                      for x in (-0.25, 0.25)]}


@pytest.mark.parametrize("spec, width", [(BIG_SPHERE, 0.5), (DUMBBELL, 0.521)])
def test_an_object_wider_than_the_bin_is_refused(spec, width):
    with pytest.raises(ObjectSpecError) as err:
        parse_object_spec(spec, "big.yaml")
    assert str(err.value).startswith("big.yaml: parts: expected an object at most 0.28 m across")
    assert f"got '{width:.3f} m'" in str(err.value)


def test_object_size_is_its_largest_width_all_parts_together(seen_objects, unseen_objects):
    rotated = {"name": "stick", "parts": [{"shape": "cylinder", "radius": 0.01, "length": 0.2,
                                           "euler": [0, 90, 45], "density": 500}]}
    assert parse_object_spec(rotated).size == pytest.approx(math.hypot(0.2, 0.02), abs=1e-3)
    assert MAX_OBJECT_SIZE == SceneConfig().bin.inner_size
    for obj in [*seen_objects.values(), *unseen_objects.values()]:
        assert 0.02 < obj.size <= MAX_OBJECT_SIZE  # the shipped sets all fit (largest: 0.14 m)


def test_eval_refuses_an_object_set_holding_an_object_larger_than_the_bin(tmp_path):
    (tmp_path / "beach_ball.yaml").write_text(json.dumps(BIG_SPHERE))
    out = run_cli("cgtl-eval", "--policy.type=heuristic", "--eval.split=custom",
                  f"--eval.objects={tmp_path}", f"--output_dir={tmp_path / 'eval'}")
    assert_one_line_error(out, "cgtl-eval", "beach_ball.yaml", "0.28 m across")
    assert not (tmp_path / "eval" / "metrics.json").exists()


# --- 2. the box pose --------------------------------------------------------------------------

@pytest.mark.parametrize("offset, words", [
    ("[nan, 0]", ["eval.box_offset", "finite"]),
    ("[0, -0.6]", ["eval.box_offset", "workbench", "expected dy in", "[-0.12, 0.50]"]),
    ("[5, 0]", ["eval.box_offset", "out of throwing range", "2.01 m/s", "expected dx in"]),
])
def test_eval_refuses_a_box_pose_outside_the_cells_region(tmp_path, offset, words):
    out = run_cli("cgtl-eval", "--policy.type=heuristic", "--eval.split=custom",
                  "--eval.objects=seen", f"--eval.box_offset={offset}",
                  f"--output_dir={tmp_path / 'eval'}", cwd=tmp_path)
    assert_one_line_error(out, "cgtl-eval", *words)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_box_region_comes_from_the_cell_and_keeps_the_papers_splits():
    region = BoxRegion(SceneConfig())
    np.testing.assert_allclose([*region.bench_low, *region.bench_high], [-0.35, -0.45, 0.60, 0.45])
    for split in ("seen", "new_position", "far_position"):
        make_split(split)  # the splits' own box poses are inside the region
    # The far position stays allowed although its farther compartments need, with drag, more
    # than the arm can do (those throws run at its limit, flagged overspeed): only the nearest
    # compartment must be in drag-free range.
    far = region.layout((0.0, 0.30), 0.0)
    needed = [region.ideal_speed(far.compartment_center(i)) for i in range(far.num_compartments)]
    # along the 31° line with 1.5 cm of cruise past r (2.06 without it, 2.31 along 45°)
    assert region.max_speed == pytest.approx(2.01, abs=0.01)
    assert min(needed) < region.max_speed and max(needed) > 0.85 * region.max_speed
    with pytest.raises(ValueError, match=r"eval.box_yaw_deg: expected a finite number"):
        make_split("custom", objects="seen", box_yaw_deg=float("inf"))
    with pytest.raises(ValueError, match=r"eval.box_offset: .*over the workbench"):
        make_split("custom", objects="seen", box_offset=[0.0, -0.1], box_yaw_deg=90.0)
    make_split("custom", objects="seen", box_offset=[0.0, 0.1], box_yaw_deg=90.0)  # turned, clear


# --- 3. malformed flag values ----------------------------------------------------------------

@pytest.mark.parametrize("command, args, named", [
    ("cgtl-eval", ["--policy.type=heuristic", "--eval.attempts=abc"],
     "--eval.attempts: expected an integer, got 'abc'"),
    ("cgtl-eval", ["--policy.type=heuristic", "--eval.box_offset=abc"],
     "--eval.box_offset: expected a list of numbers, e.g. [0.0, 0.1], got 'abc'"),
    ("cgtl-eval", ["--policy.type=heuristic", "--eval.max_failures_in_a_row=-2"],
     "eval.max_failures_in_a_row: expected an integer >= 0 (0: off), got -2"),
    ("cgtl-eval", ["--policy.type=heuristic", "--policy.precision=half"],
     "policy.precision: expected one of ['auto', 'fp32', 'bf16'], got 'half'"),
    ("cgtl-eval", ["--policy.type=heuristic", "--policy.aim_height=roof"],
     "policy.aim_height: expected one of ['floor', 'object_centre'], got 'roof'"),
    ("cgtl-eval", ["--policy.type=heuristic", "--policy.aim_beyond=0.3"],
     "policy.aim_beyond: expected metres in [-0.055, 0.055] (within half a compartment), got 0.3"),
    ("cgtl-eval", ["--policy.type=heuristic", "--policy.grasp_rerank_views=3"],
     "policy.grasp_rerank_views: expected one of [2, 4], got 3"),
    ("cgtl-eval", ["--policy.type=heuristic", "--scene.noslip_iterations=-1"],
     "scene.noslip_iterations: expected an integer >= 0, got -1"),
    ("cgtl-eval", ["--policy.type=heuristic", "--scene.throw.release_lead=0.05"],
     "scene.throw.release_lead: expected seconds in [0, 0.0135] (the cruise before r at max_speed), got 0.05"),
    ("cgtl-eval", ["--policy.type=heuristic", "--scene.throw.follow_through=0"],
     "scene.throw.follow_through: expected metres > 0, got 0.0"),
    ("cgtl-eval", ["--policy.type=heuristic", "--scene.throw.centre_forward=sometimes"],
     "scene.throw.centre_forward: expected one of never, beyond_reach, always, got 'sometimes'"),
    ("cgtl-eval", ["--policy.type=heuristic", "--eval.attemps=3"],
     "--eval.attemps: not a flag of this command (did you mean --eval.attempts?)"),
    ("cgtl-record", ["--dataset.num_episodes=ten"],
     "--dataset.num_episodes: expected an integer, got 'ten'"),
    ("cgtl-bench-paper", ["--far_study=perhaps"], "--far_study: expected true or false, got 'perhaps'"),
    ("cgtl-demo", ["--scene.box_offset=[1]"],
     "--scene.box_offset: expected a list of 2 numbers, e.g. [0.0, 0.1], got '[1]'"),
])
def test_malformed_flag_values_are_one_line_naming_the_flag(command, args, named):
    assert_one_line_error(run_cli(command, *args), command, named)


def test_train_names_the_malformed_flag():
    out = run_cli("cgtl-train", f"--config={REPO_ROOT / 'policies' / 'are_net.yaml'}", "--steps=many")
    assert_one_line_error(out, "cgtl-train", "--steps: expected an integer, got 'many'")


@pytest.mark.parametrize("flag, named", [
    ("--policy.precision=half", "--policy.precision: expected one of ['auto', 'fp32', 'bf16'], got 'half'"),
    ("--policy.reference=magic", "--policy.reference: expected one of ['ltr', 'ipe', 'none'], got 'magic'"),
    ("--policy.aim_height=roof", "--policy.aim_height: expected one of ['floor', 'object_centre'], got 'roof'"),
    ("--policy.reward.counterfactual_height=sky",
     "--policy.reward.counterfactual_height: expected one of ['target', 'touchdown'], got 'sky'"),
])
def test_train_names_the_policy_field_its_config_refuses(flag, named):
    out = run_cli("cgtl-train", f"--config={REPO_ROOT / 'policies' / 'cgtl.yaml'}", flag)
    assert_one_line_error(out, "cgtl-train", named)


def test_parse_flags_names_config_file_fields_and_bad_yaml(tmp_path):
    good = parse_flags(EvalConfig, ["--eval.attempts=7", "--eval.box_offset=[0, 0.1]"])
    assert good.eval.attempts == 7 and good.eval.box_offset == [0, 0.1]
    config = tmp_path / "eval.yaml"
    config.write_text("eval:\n  rounds: three\n")
    with pytest.raises(FlagError, match=rf"^{config}: eval.rounds: expected an integer, got 'three'$"):
        parse_flags(EvalConfig, [f"--config_path={config}"])
    config.write_text("eval:\n  colour: red\n")
    with pytest.raises(FlagError, match=rf"^{config}: eval: unknown field\(s\) colour"):
        parse_flags(EvalConfig, [f"--config_path={config}"])
    config.write_text("eval: [unclosed\n")
    with pytest.raises(FlagError, match=rf"^{config}: not valid YAML"):
        parse_flags(EvalConfig, [f"--config_path={config}"])
    with pytest.raises(FlagError, match=r"^--config_path: no such config file: .*missing.yaml$"):
        parse_flags(EvalConfig, [f"--config_path={tmp_path / 'missing.yaml'}"])
    with pytest.raises(FlagError, match=r"^--eval.attempts: expected a value"):
        parse_flags(EvalConfig, ["--eval.attempts"])
    with pytest.raises(FlagError, match=r"^--eval.box_offset: expected a list of numbers.*got '\[1, 2'$"):
        parse_flags(EvalConfig, ["--eval.box_offset=[1, 2"])
    assert expected(tuple[float, float]) == "a list of 2 numbers, e.g. [0.0, 0.1]"
    assert expected(bool | None) == "true or false"


# --- 4. the flag the user typed ----------------------------------------------------------------

def test_a_missing_object_directory_names_the_eval_flag(tmp_path):
    out = run_cli("cgtl-eval", "--policy.type=heuristic", "--eval.split=custom",
                  "--eval.objects=/nonexistent", f"--output_dir={tmp_path}")
    line = assert_one_line_error(out, "cgtl-eval", "eval.objects", "/nonexistent")
    assert "scene.objects" not in line
    with pytest.raises(ObjectSpecError, match="^scene.objects: expected an object-set name"):
        load_object_set("/nonexistent")  # the scene's own field keeps its name


# --- 5. --help on every command ------------------------------------------------------------------

def console_scripts() -> list[str]:
    import tomllib

    return sorted(tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]["scripts"])


@pytest.mark.parametrize("command", console_scripts())
def test_every_command_prints_its_help(command):
    # argparse reads help texts as %-formats: a field comment with "93.8 %" once made --help a traceback
    out = run_cli(command, "--help", timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
    assert command in out.stdout and ("usage" in out.stdout or "--" in out.stdout), out.stdout[:500]


def test_help_keeps_a_literal_percent_of_a_field_comment(capsys):
    import dataclasses

    @dataclasses.dataclass
    class Share:
        rate: float = 0.5  # a share of the attempts (50 % by default)

    with pytest.raises(SystemExit) as stop:
        parse_flags(Share, ["--help"])
    assert stop.value.code == 0
    assert "(50 % by default)" in capsys.readouterr().out


# --- 15. the cell's README says what each body, site and camera is -----------------------------

def test_model_readmes_cite_public_sources_and_name_every_body_and_site():
    from cgtl_lr.paths import MODELS_ROOT
    from cgtl_lr.sim.cell import build_cell

    ur3 = (MODELS_ROOT / "ur3" / "README.md").read_text()
    assert "shared/" not in ur3 and "ur3.md" not in ur3
    assert "https://www.universal-robots.com/articles/ur/application-installation/dh-parameters" in ur3
    assert "UR3 Technical Specifications" in ur3
    cell_readme = (MODELS_ROOT / "cell" / "README.md").read_text()
    cell = build_cell(SceneConfig(num_objects=1), load_object_set("seen")[:1], np.random.default_rng(0))
    import mujoco

    for kind, count in ((mujoco.mjtObj.mjOBJ_BODY, cell.model.nbody),
                        (mujoco.mjtObj.mjOBJ_SITE, cell.model.nsite),
                        (mujoco.mjtObj.mjOBJ_CAMERA, cell.model.ncam)):
        for i in range(count):
            name = mujoco.mj_id2name(cell.model, kind, i)
            if name and name != "world":
                shown = "object_<i>" if name.startswith("object_") else name
                assert f"`{shown}`" in cell_readme, name
    assert "Why the box stands where it does" in cell_readme
