"""Shared fixtures. Every test runs headless on the CPU (MUJOCO_GL=egl set by cgtl_lr)."""

from __future__ import annotations

import numpy as np
import pytest

import cgtl_lr  # noqa: F401  (chooses the GL backend and registers the Gymnasium env)
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.objects import load_object_set
from cgtl_lr.sim.simulator import GraspThrowSimulator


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
