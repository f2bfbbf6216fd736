"""The configuration files at the repository root parse and say what the code does; every
default lives once, in the config dataclasses."""

import dataclasses
import typing
from pathlib import Path

import draccus
import pytest
import yaml

import cgtl_lr.policies.are_net  # noqa: F401  (registers the policy config types)
from cgtl_lr.learning.cgtl_training import AreNetFirstConfig, CGTLTrainPipeline
from cgtl_lr.paths import config_root
from cgtl_lr.policies.cgtl import METHOD_CONFIGS
from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.scripts.train import config_class, policy_type
from cgtl_lr.sim.config import SceneConfig

CGTL_YAML = config_root() / "policies" / "cgtl.yaml"
SPELLED_OUT = config_root() / "recorders" / "scenes" / "default.yaml"  # SceneConfig written out


def test_default_scene_file_matches_the_code_defaults():
    parsed = draccus.parse(config_class=SceneConfig, config_path=str(SPELLED_OUT), args=[])
    assert parsed == SceneConfig()


def test_recording_configs_parse():
    for name in ("demo", "sim_seen", "sim_seen_full", "sim_unseen"):
        cfg = draccus.parse(config_class=RecordConfig,
                            config_path=str(config_root() / "recorders" / f"{name}.yaml"), args=[])
        cfg.validate()
        assert cfg.dataset.repo_id.startswith("local/")
    cfg = draccus.parse(config_class=RecordConfig, args=["--scene.objects=unseen", "--workers=2",
                                                         "--policy.type=random", "--resume=true"])
    assert cfg.scene.objects == "unseen" and cfg.workers == 2 and cfg.resume


# ----------------------------------------------------------------------------- defaults once
def file_config_class(path: Path) -> type:
    """The dataclass a configuration file under policies/ or recorders/ is parsed into."""
    if path.parent.name == "policies":
        return config_class(policy_type([f"--config_path={path}"]))
    return SceneConfig if path.parent.name == "scenes" else RecordConfig


def repeated_defaults(data: dict, parsed, default, prefix: str = "") -> list[str]:
    """The keys of a configuration file's mapping whose parsed value is the dataclass default.
    A choice (`policy: {type: g_ipe, ...}`) is compared with the defaults of the chosen type."""
    repeats = []
    for key, value in data.items():
        got, want = getattr(parsed, key), getattr(default, key)
        if isinstance(value, dict) and dataclasses.is_dataclass(got):
            if type(got) is not type(want):  # a choice type: its own defaults, `type` is the choice
                want = type(got)()
                value = {k: v for k, v in value.items() if k != "type"}
            repeats += repeated_defaults(value, got, want, f"{prefix}{key}.")
        elif got == want:
            repeats.append(f"{prefix}{key}")
    return repeats


def config_files() -> list[Path]:
    root = config_root()
    files = sorted([*(root / "policies").rglob("*.yaml"), *(root / "recorders").rglob("*.yaml")])
    return [f for f in files if f != SPELLED_OUT]


@pytest.mark.parametrize("path", config_files(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_no_config_file_repeats_a_default(path):
    cls = file_config_class(path)
    parsed = draccus.parse(config_class=cls, config_path=str(path), args=[])
    data = yaml.safe_load(path.read_text()) or {}
    assert repeated_defaults(data, parsed, cls()) == [], f"{path}: set to the dataclass default"


def test_repeated_defaults_are_found(tmp_path):
    path = tmp_path / "repeats.yaml"
    path.write_text("policy: {type: g_ipe, reference: ipe, fusion_channels: 64}\n"
                    "algorithm: {cql_alpha: 0.0, batch_size: 4}\n"
                    "online: {attempts: 200, scene: {num_objects: 6, objects: unseen}}\n"
                    "offline_steps: 300\nseed: 1\n")
    parsed = draccus.parse(config_class=CGTLTrainPipeline, config_path=str(path), args=[])
    assert sorted(repeated_defaults(yaml.safe_load(path.read_text()), parsed, CGTLTrainPipeline())) == [
        "algorithm.cql_alpha", "offline_steps", "online.attempts", "online.scene.num_objects",
        "policy.reference"]
    recording = tmp_path / "recording.yaml"
    recording.write_text("policy: {type: heuristic}\ndataset: {repo_id: local/x, num_episodes: 10}\n")
    parsed = draccus.parse(config_class=RecordConfig, config_path=str(recording), args=[])
    assert repeated_defaults(yaml.safe_load(recording.read_text()), parsed, RecordConfig()) == [
        "policy.type", "dataset.num_episodes"]


def defaults_off_their_class(obj, prefix: str = "") -> list[str]:
    """Nested dataclass defaults that differ from their field's class defaults. draccus builds
    a partly overridden nested config (`--online.scene.objects=unseen`) from the class, so such a
    default would be lost as soon as one of its fields is set."""
    off = []
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if not dataclasses.is_dataclass(value):
            continue
        cls = hints[f.name]
        if not isinstance(cls, type):  # a choice (`policy: PreTrainedConfig | None`): the chosen type
            cls = type(value)
        if value != cls():
            off.append(f"{prefix}{f.name}")
        off += defaults_off_their_class(value, f"{prefix}{f.name}.")
    return off


@pytest.mark.parametrize("kind", ["are_net", *METHOD_CONFIGS])
def test_nested_defaults_survive_partial_overrides(kind):
    cfg = draccus.parse(config_class=config_class(kind), args=[f"--policy.type={kind}"])
    assert defaults_off_their_class(cfg) == []


def test_setting_one_nested_field_keeps_the_others():
    cfg = draccus.parse(config_class=CGTLTrainPipeline, args=[
        f"--config_path={CGTL_YAML}", "--policy.type=cgtl_minus", "--policy.reward.distance_scale=0.1",
        "--online.scene.objects=unseen", "--are_net.batch_size=4"])
    assert cfg.policy.reward.distance_scale == 0.1 and not cfg.policy.reward.include_throw
    assert cfg.online.scene.objects == "unseen" and cfg.online.scene.num_objects == 6
    assert cfg.are_net.batch_size == 4 and cfg.are_net.steps == AreNetFirstConfig().steps


# ----------------------------------------------------------------------------- the method switch
# What each method of the paper switches (policies/README.md): throw reference, MTC-Net
# compensates, r_t inside r_g, MTC-Net's inputs (mass, Q_g, ARE-Net's features), shared
# encoders, grasp learning online.
SWITCHES = ("reference", "compensation", "include_throw", "mtc_uses_mass", "mtc_uses_grasp_affordance",
            "mtc_uses_are_features", "shared_encoders", "grasp_learning_online")
METHODS = {
    "cgtl": ("ltr", True, True, True, True, True, True, True),
    "cgtl_i": ("ltr", True, True, True, True, True, False, True),
    "cgtl_minus": ("ltr", True, False, True, False, True, True, True),
    "g_ltr": ("ltr", False, False, True, True, True, True, True),
    "g_ipe": ("ipe", False, False, True, True, True, True, True),
    "rpgt": ("ipe", True, False, False, False, False, True, False),
    "cgtl_1": ("none", True, True, False, False, True, True, True),
    "cgtl_2": ("ltr", True, True, False, False, True, True, True),
    "cgtl_3": ("ltr", True, True, True, False, True, True, True),
    "cgtl_4": ("ltr", True, True, False, True, True, True, True),
}


def switches(policy) -> tuple:
    return tuple(policy.reward.include_throw if name == "include_throw" else getattr(policy, name)
                 for name in SWITCHES)


def test_every_method_has_its_switches():
    assert set(METHODS) == set(METHOD_CONFIGS)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_the_one_yaml_trains_each_method(method):
    args = [f"--config_path={CGTL_YAML}", f"--policy.type={method}"]
    assert policy_type(args) == method
    cfg = draccus.parse(config_class=config_class(method), args=args)
    assert type(cfg.policy) is METHOD_CONFIGS[method] and cfg.policy.type == method
    assert dict(zip(SWITCHES, switches(cfg.policy))) == dict(zip(SWITCHES, METHODS[method]))
    assert cfg.resolved_output_dir(cfg.policy.type) == Path("outputs") / "train" / method
    # The shared settings are the same for every method.
    assert cfg.algorithm == type(cfg.algorithm)() and cfg.online == type(cfg.online)()
    assert cfg.policy.rotations == SceneConfig().grasp.rotations  # Q_g's channels: the cell's grasp angles
    given = draccus.parse(config_class=config_class(method), args=[*args, "--output_dir=runs/x"])
    assert given.resolved_output_dir(method) == Path("runs/x")


def test_the_file_names_the_default_method_and_the_command_line_wins():
    assert policy_type([f"--config_path={CGTL_YAML}"]) == "cgtl"
    assert policy_type([f"--config_path={CGTL_YAML}", "--policy.type", "rpgt"]) == "rpgt"
    assert policy_type(["--policy.type=g_ltr", f"--config_path={CGTL_YAML}", "--policy.type=g_ipe"]) == "g_ipe"
    assert policy_type([]) is None
    with pytest.raises(FileNotFoundError, match="--config: no such file"):
        policy_type(["--config_path=policies/nothing.yaml"])


def test_train_command_names_the_flag_for_an_unknown_type(capsys):
    from cgtl_lr.scripts.train import main

    assert main(["--config", str(CGTL_YAML), "--policy.type=cgtl_9"]) == 2
    err = capsys.readouterr().err
    assert "policy.type: expected one of" in err and "'cgtl_9'" in err and "Traceback" not in err


def test_are_net_file_parses_to_the_are_net_trainer():
    path = config_root() / "policies" / "are_net.yaml"
    cfg = draccus.parse(config_class=file_config_class(path), config_path=str(path), args=["--steps=5"])
    assert cfg.policy.type == "are_net" and cfg.steps == 5 and cfg.output_dir == "outputs/train/are_net"


# ----------------------------------------------------------------------------- the bench
def test_bench_presets_hold_only_what_differs_from_the_defaults():
    from cgtl_lr.evaluation.bench_paper import PRESETS, training_defaults

    defaults = training_defaults()
    train, policy = CGTLTrainPipeline(), METHOD_CONFIGS["cgtl"]()
    assert defaults == {"recording": "sim_seen", "are_net_steps": train.are_net.steps,
                        "grasp_offline_steps": train.offline_steps, "offline_steps": train.offline_steps, "online_attempts": train.online.attempts,
                        "backbone": policy.backbone, "are_backbone": policy.are_backbone, "device": "cpu"}
    for name, preset in PRESETS.items():
        assert set(preset) <= set(defaults), name
        assert [k for k, v in preset.items() if defaults[k] == v] == [], name


def test_bench_shares_one_grasp_net_per_grasp_reward():
    from cgtl_lr.evaluation.bench_paper import ALL_METHODS, grasp_groups

    groups = grasp_groups(ALL_METHODS)
    assert sorted(map(sorted, groups.values())) == [
        ["cgtl", "cgtl_1", "cgtl_2", "cgtl_3", "cgtl_4", "cgtl_i"],  # r_g = r_0 + w r_t
        ["cgtl_minus", "g_ipe", "g_ltr", "rpgt"]]  # r_g = r_0
    assert all(name == f"grasp_{methods[0]}" for name, methods in groups.items())
    assert grasp_groups(["g_ltr", "cgtl"]) == {"grasp_g_ltr": ["g_ltr"], "grasp_cgtl": ["cgtl"]}


def test_bench_budget_is_the_defaults_with_the_preset_and_the_overrides():
    from cgtl_lr.evaluation.bench_paper import BenchPaperConfig

    from cgtl_lr.evaluation.bench_paper import PRESETS, training_defaults

    assert BenchPaperConfig().budget() == {**training_defaults(), **PRESETS["reduced"]}
    full = BenchPaperConfig(preset="full", offline_steps=7, device="cpu").budget()
    assert (full["recording"], full["offline_steps"], full["online_attempts"], full["backbone"]) == (
        "sim_seen_full", 7, 2000, "resnet50")
    with pytest.raises(ValueError, match="preset: expected one of"):
        BenchPaperConfig(preset="huge").budget()


@pytest.mark.parametrize("method", sorted(METHODS))
def test_bench_train_args_train_the_method_with_the_budget(method, tmp_path):
    from cgtl_lr.evaluation.bench_paper import BenchPaperConfig, train_args

    bench = BenchPaperConfig(seed=4, progress=False)
    budget = {**bench.budget(), "offline_steps": 12, "online_attempts": 3, "backbone": "resnet34",
              "are_backbone": "resnet34"}
    run_dir = tmp_path / "methods" / method
    args = train_args(method, bench, budget, "local/tiny", tmp_path / "data", "ckpt/are_net", run_dir,
                      grasp_from=tmp_path / "shared" / "g")
    cfg = draccus.parse(config_class=CGTLTrainPipeline, args=args)
    assert cfg.grasp_from == str(tmp_path / "shared" / "g")
    assert cfg.are_features_cache == str(tmp_path / "shared" / "are_features.npz")  # one for every method
    assert type(cfg.policy) is METHOD_CONFIGS[method]
    assert dict(zip(SWITCHES, switches(cfg.policy))) == dict(zip(SWITCHES, METHODS[method]))
    assert (cfg.offline_steps, cfg.online.attempts, cfg.seed, cfg.progress, cfg.resume) == (12, 3, 4, False, True)
    assert (cfg.policy.backbone, cfg.policy.are_backbone, cfg.policy.device) == ("resnet34", "resnet34", "cpu")
    assert (cfg.dataset.repo_id, cfg.dataset.root, cfg.policy.are_net_path) == (
        "local/tiny", str(tmp_path / "data"), "ckpt/are_net")
    assert cfg.resolved_output_dir(method) == run_dir
    assert cfg.algorithm == type(cfg.algorithm)() and cfg.policy.reward == type(cfg.policy.reward)()
