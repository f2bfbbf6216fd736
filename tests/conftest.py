"""Shared fixtures. Every test runs headless on the CPU (MUJOCO_GL=egl set by cgtl_lr)."""

from __future__ import annotations

import numpy as np
import pytest

import os

import cgtl_lr  # noqa: F401  (chooses the GL backend and registers the Gymnasium env)
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.objects import load_object_set
from cgtl_lr.sim.simulator import GraspThrowSimulator
from cgtl_lr.utils.threads import configure_torch_threads

# Under pytest-xdist (`make test` runs two workers) every worker, and every command a test
# starts, gets its share of the cores: two workers of two torch threads each would thrash.
if os.environ.get("PYTEST_XDIST_WORKER_COUNT"):
    os.environ.setdefault("CGTL_TORCH_THREADS",
                          str(max(1, (os.cpu_count() or 1) // int(os.environ["PYTEST_XDIST_WORKER_COUNT"]))))
    configure_torch_threads()


@pytest.fixture(scope="session")
def seen_objects():
    return {o.name: o for o in load_object_set("seen")}


@pytest.fixture(scope="session")
def unseen_objects():
    return {o.name: o for o in load_object_set("unseen")}


def isolated(obj, seed: int = 0, **scene) -> GraspThrowSimulator:
    """A bin session holding only `obj`."""
    sim = GraspThrowSimulator(SceneConfig(num_objects=1, **scene), objects=[obj])
    sim.reset(seed=seed)
    return sim


def object_pixels(sim: GraspThrowSimulator, index: int = 0) -> tuple[np.ndarray, np.ndarray]:
    seg = sim.observe(with_segmentation=True).segmentation
    ys, xs = np.nonzero(seg == index)
    return xs, ys


def tiny_record_config(root, *, episodes=2, attempts=3, objects=3, seed=0, **kw):
    from cgtl_lr.recorders.config import DatasetRecordConfig, EpisodeConfig, RecordConfig

    return RecordConfig(
        dataset=DatasetRecordConfig(repo_id="local/tiny", root=str(root), num_episodes=episodes),
        episode=EpisodeConfig(max_attempts=attempts), scene=SceneConfig(num_objects=objects),
        seed=seed, progress=False, **kw)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A small recorded dataset (2 bin sessions of up to 3 attempts), recorded once."""
    from cgtl_lr.recorders.recorder import record

    root = tmp_path_factory.mktemp("recorded") / "tiny"
    summary = record(tiny_record_config(root))
    return root, summary
