"""Recording on Ray (`--executor=ray`): the shards as Ray tasks on a local Ray instance that the
test starts on 127.0.0.1 with 2 CPUs; a task killed mid-shard is retried and resumes its shard."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from cgtl_lr.datasets.validate import validate_dataset
from cgtl_lr.recorders.recorder import record

from cli import REPO_ROOT, assert_one_line_error, run_cli
from conftest import tiny_record_config
from test_resume_and_workers import assert_same_episodes, numeric_frames



@pytest.fixture(scope="module")
def local_ray(tmp_path_factory):
    """A Ray instance of this machine alone (loopback, 2 CPUs), with the fault hook installed
    in its workers; shut down after the module's tests."""
    from cgtl_lr.recorders.ray_shards import LOOPBACK_ONLY

    # Read at ray's first import: then Ray starts on 127.0.0.1, never the machine's own address.
    assert "ray" not in sys.modules or os.environ.get(LOOPBACK_ONLY[0]) == LOOPBACK_ONLY[1]
    os.environ[LOOPBACK_ONLY[0]] = LOOPBACK_ONLY[1]
    import ray
    from support.ray_faults import MARKER_ENV

    marker = tmp_path_factory.mktemp("ray") / "killed"
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"worker_process_setup_hook": "support.ray_faults.install",
                          "env_vars": {MARKER_ENV: str(marker), "OMP_NUM_THREADS": "1",
                                       "PYTHONPATH": os.pathsep.join([str(REPO_ROOT / "tests"), str(REPO_ROOT)])}})
    try:
        assert {n["NodeManagerAddress"] for n in ray.nodes()} == {"127.0.0.1"}
        yield marker
    finally:
        ray.shutdown()


def test_a_ray_recording_with_a_killed_task_equals_the_local_one(local_ray, tmp_path):
    """3 episodes in 2 shards (shard 0: episodes 0 and 2). Shard 0's worker dies after
    episode 0; Ray runs the task again, which resumes the shard and records episode 2 alone."""
    marker = local_ray
    on_ray = tmp_path / "on_ray"
    summary = record(tiny_record_config(on_ray, episodes=3, workers=2, executor="ray"))
    assert marker.exists(), "the fault hook never killed shard 0's worker"
    writes = [line.split() for line in Path(str(marker) + ".log").read_text().splitlines()]
    episodes = sorted((shard, int(e)) for shard, e, _ in writes)
    assert episodes == [("shard-00", 0), ("shard-00", 2), ("shard-01", 1)]  # each once
    shard0_pids = {pid for shard, _, pid in writes if shard == "shard-00"}
    assert len(shard0_pids) == 2  # episode 2 was recorded by the retried task, in a new worker
    assert summary.episodes == 3 and validate_dataset(on_ray) == []
    assert not (tmp_path / ".on_ray.shards").exists()

    local = tmp_path / "local"
    record(tiny_record_config(local, episodes=3, workers=2))
    assert_same_episodes(numeric_frames(on_ray), numeric_frames(local), [0, 1, 2])


@pytest.mark.parametrize("flags, named", [
    (["--executor=slurm"], ["executor", "'local', 'ray'", "'slurm'"]),
    (["--ray.address=auto"], ["ray.address", "--executor=ray"]),
])
def test_bad_executor_flags_get_one_line(tmp_path, flags, named):
    out = run_cli("cgtl-record", f"--dataset.root={tmp_path / 'd'}", "--progress=false", *flags)
    assert_one_line_error(out, "cgtl-record", *named)
    assert not (tmp_path / "d").exists()


def test_the_ray_executor_without_ray_installed_says_what_to_install(tmp_path, monkeypatch):
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else find_spec(name, *a))
    with pytest.raises(ValueError, match=r"^executor: ray is not installed; .*\[cluster\]"):
        tiny_record_config(tmp_path, executor="ray").validate()
