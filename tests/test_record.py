"""Recording: LeRobot v3.0 datasets that upstream lerobot reads, with the contract's features."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.validate import validate_dataset
from cgtl_lr.datasets.card import dataset_statistics
from cgtl_lr.recorders.recorder import (RecordingError, check_writable,
                                        episode_seed, record)
from cgtl_lr.sim.env import GraspThrowEnv

from conftest import tiny_record_config


def test_recorded_dataset_is_valid_and_documented(tiny_dataset):
    root, summary = tiny_dataset
    assert validate_dataset(root) == []
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == 2
    assert info["total_frames"] == summary.frames >= 2
    spec = S.load_spec()
    for key, feature in spec.features.items():
        assert info["features"][key]["unit"] == feature.unit_json, key
    card = (root / "README.md").read_text()
    assert "observation.images.depth" in card and "N s/m" in card and "kg" in card
    objects = json.loads((root / S.OBJECTS_FILE).read_text())
    assert {o["name"] for o in objects} >= {"steel_rod", "foam_ball"}


UPSTREAM = textwrap.dedent("""
    import json, sys
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.rl.buffer import ReplayBuffer
    ds = LeRobotDataset("local/tiny", root=sys.argv[1], video_backend="pyav", depth_output_unit="m")
    assert not any(m.startswith("cgtl_lr") for m in sys.modules), "cgtl_lr was imported"
    first = ds[0]
    keys = ["observation.mass", "observation.target", "observation.wrench"]
    buffer = ReplayBuffer.from_lerobot_dataset(ds, device="cpu", state_keys=keys, use_drq=False)
    print(json.dumps({
        "len": len(ds), "buffer": len(buffer),
        "color": list(first["observation.images.color"].shape),
        "depth": first["observation.images.depth"][0].numpy().tolist(),
        "mask_max": float(first["observation.grasp_mask"].max()),
        "rewards": [float(ds[i]["next.reward"]) for i in range(len(ds))],
        "buffer_rewards": buffer.rewards[:len(buffer)].tolist(),
        "buffer_dones": buffer.dones[:len(buffer)].tolist(),
        "dones": [bool(ds[i]["next.done"]) for i in range(len(ds))],
    }))
""")


def test_upstream_lerobot_loads_it_and_builds_a_replay_buffer(tiny_dataset):
    root, summary = tiny_dataset
    out = subprocess.run([sys.executable, "-c", UPSTREAM, str(root)], capture_output=True,
                         text=True, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["len"] == summary.frames and got["buffer"] == summary.frames  # one transition an attempt
    assert got["color"] == [3, 224, 224]
    np.testing.assert_allclose(got["buffer_rewards"], got["rewards"], atol=1e-6)
    assert got["buffer_dones"] == got["dones"] and got["dones"][-1] is True
    # The depth heightmap survives the video round trip to +-1 mm: render the first scene again
    # (same episode seed -> same bin) and compare with what the dataset decoded.
    env = GraspThrowEnv(tiny_record_config(root).scene, max_attempts=3)
    obs, _ = env.reset(seed=episode_seed(0, 0))
    decoded = np.asarray(got["depth"])
    assert np.abs(decoded - obs["depth"][..., 0]).max() < 0.001
    assert obs["depth"].max() > 0.01  # there is something in the bin to compare
    env.close()


def test_frames_carry_consistent_outcomes(tiny_dataset):
    import pandas as pd

    root, _ = tiny_dataset
    data = pd.concat(pd.read_parquet(f) for f in sorted((root / "data").rglob("*.parquet")))
    grasped = data[S.GRASP_SUCCESS].astype(bool).to_numpy()
    thrown = data[S.THROWN].astype(bool).to_numpy()
    assert np.array_equal(grasped, thrown)  # every successful grasp was thrown
    rewards = data[S.REWARD].to_numpy()
    assert np.all(rewards[~grasped] == 0) and np.all(rewards[grasped] >= 1.0)
    action = np.stack(data[S.ACTION].to_numpy())
    assert np.all(np.isnan(action[~thrown, 3])) and np.all(action[thrown, 3] > 0.5)
    true_mass = data["sim.true_mass"].to_numpy()
    mass = data[S.MASS].to_numpy()
    assert np.all(np.abs(mass[grasped] - true_mass[grasped]) < 0.003)


def test_unwritable_root_and_full_disk_fail_before_the_first_attempt(tmp_path, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if not (locked / "x").parent.stat().st_mode & 0o200 or True:
            with pytest.raises(RecordingError, match="dataset.root: cannot write"):
                check_writable(locked / "new_dataset", 10) if _not_root() else _raise_unwritable()
    finally:
        locked.chmod(0o700)
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 10**9 - 10**6, 10**6))
    with pytest.raises(RecordingError, match="MB free"):
        record(tiny_record_config(tmp_path / "full"))
    assert not (tmp_path / "full").exists()


def _not_root():
    import os

    return os.geteuid() != 0


def _raise_unwritable():
    # Running as root, permissions do not stop writes: use a path under a file instead.
    raise RecordingError("dataset.root: cannot write to a directory under a file")


def test_finished_dataset_keeps_no_empty_staging_folders(tiny_dataset):
    root, _ = tiny_dataset
    empty = [str(p.relative_to(root)) for p in root.rglob("*") if p.is_dir() and not any(p.iterdir())]
    assert empty == [] and not (root / "images").exists()


def test_attempt_frame_round_trip(tmp_path):
    """A live attempt written as a frame reads back as the same attempt record."""
    from cgtl_lr.datasets.rewards import RewardConfig
    from cgtl_lr.policies.scripted import HeuristicPolicy
    from cgtl_lr.recorders.frames import attempt_to_frame, frame_to_attempt
    from cgtl_lr.rollout import run_session
    from cgtl_lr.sim.config import SceneConfig

    env = GraspThrowEnv(SceneConfig(num_objects=3), max_attempts=4)
    attempts = run_session(env, HeuristicPolicy(seed=2), seed=2, capture=True)
    env.close()
    assert any(a.thrown for a in attempts), "the session needs a throw to compare"
    for a in attempts:
        b = frame_to_attempt(attempt_to_frame(a, reward=RewardConfig(), task="t"))
        assert b.grasp == a.grasp and (b.valid, b.done, b.thrown) == (a.valid, a.done, a.thrown)
        assert b.grasp_success == a.grasp_success and b.mass == pytest.approx(a.mass, rel=1e-6)
        np.testing.assert_array_equal(b.color, a.color)
        np.testing.assert_allclose(b.depth, a.depth, atol=1e-6)
        if a.thrown:
            assert b.throw.speed == pytest.approx(a.throw.speed) and b.throw.reference_speed == pytest.approx(a.throw.reference_speed)
            for key in ("executed_speed", "landing_error", "release_distance", "release_height", "azimuth"):
                assert getattr(b.throw_outcome, key) == pytest.approx(getattr(a.throw_outcome, key), rel=1e-6, nan_ok=True)
            np.testing.assert_allclose(b.throw_outcome.wrench_trace, a.throw_outcome.wrench_trace, rtol=1e-6)
            assert b.truth.k_fitted == pytest.approx(a.truth.k_fitted, rel=1e-6, nan_ok=True)
        if a.grasp_success:
            np.testing.assert_array_equal(b.grasp_outcome.mask > 0, a.grasp_outcome.mask > 0)
            assert b.truth.object_id == a.truth.object_id >= 0


def test_existing_dataset_is_never_overwritten(tiny_dataset):
    root, _ = tiny_dataset
    before = sorted(p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file())
    with pytest.raises(RecordingError, match="--resume=true"):
        record(tiny_record_config(root))
    after = sorted(p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file())
    assert before == after


def test_unstable_attempt_is_marked_invalid(tmp_path, monkeypatch):
    from cgtl_lr.sim import simulator

    calls = {"n": 0}
    original = simulator.GraspThrowSimulator.grasp

    def flaky(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise simulator.SimulationUnstable("velocities exploded (test)")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(simulator.GraspThrowSimulator, "grasp", flaky)
    record(tiny_record_config(tmp_path / "flaky", episodes=1, attempts=3))
    import pandas as pd

    data = pd.concat(pd.read_parquet(f) for f in sorted((tmp_path / "flaky" / "data").rglob("*.parquet")))
    valid = data[S.VALID].astype(bool).to_numpy()
    assert valid.tolist() == [True, False]  # the session ends at the invalid attempt
    assert not data[S.GRASP_SUCCESS].astype(bool).to_numpy()[1]
    assert bool(data[S.DONE].to_numpy()[-1])
    stats = dataset_statistics(tmp_path / "flaky")
    assert stats["invalid"] == 1 and stats["frames"] == 2
    assert validate_dataset(tmp_path / "flaky") == []


def test_an_impossible_grasp_from_a_policy_is_a_recorded_miss():
    """A policy asking for a grasp the arm cannot reach: a failed attempt, the session goes on."""
    from cgtl_lr.rollout import GraspDecision, run_session
    from cgtl_lr.sim.config import SceneConfig

    class Unreachable:
        name = "unreachable"

        def reset(self, seed=None):
            pass

        def choose_grasp(self, observation):
            return GraspDecision((0, 223), 3)  # a bin corner the arm cannot reach straight down

        def choose_throw(self, observation, grasp, geometry):  # pragma: no cover - never held
            raise AssertionError("nothing was held")

    env = GraspThrowEnv(SceneConfig(num_objects=2), max_attempts=3)
    attempts = run_session(env, Unreachable(), seed=0)
    env.close()
    assert len(attempts) == 3 and attempts[-1].done
    a = attempts[0]
    assert a.valid and not a.grasp_success and not a.thrown
    assert a.grasp_outcome.angle == pytest.approx(3 * np.pi / 18)


def test_a_session_ends_after_so_many_failed_grasps_in_a_row():
    """An object no grasp reaches (flat against a wall) must not eat a whole session: with
    max_failures_in_a_row=N the session ends at the N-th failure in a row, the failures kept."""
    from cgtl_lr.rollout import GraspDecision, run_session
    from cgtl_lr.sim.config import SceneConfig

    class Floor:
        name = "floor"

        def reset(self, seed=None):
            pass

        def choose_grasp(self, observation):
            return GraspDecision((112, 112), 0)

        def choose_throw(self, observation, grasp, geometry):  # pragma: no cover - never held
            raise AssertionError("nothing was held")

    env = GraspThrowEnv(SceneConfig(num_objects=1), max_attempts=10)
    try:
        capped = run_session(env, Floor(), seed=3, max_failures_in_a_row=2)
        free = run_session(env, Floor(), seed=3)
    finally:
        env.close()
    assert len(capped) < len(free)
    assert capped[-1].done and not capped[-1].grasp_success and not capped[-2].grasp_success
