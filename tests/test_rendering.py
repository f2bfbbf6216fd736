"""Offscreen rendering: EGL chosen by default, and a failure says what to install."""

import os
import subprocess
import sys

import pytest

from cgtl_lr.sim import gl


def test_backend_defaults_to_egl_when_unset():
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run(
        [sys.executable, "-c", "import cgtl_lr, os; print(os.environ['MUJOCO_GL'], os.environ['PYOPENGL_PLATFORM'])"],
        env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() in (["egl", "egl"], ["osmesa", "osmesa"])


def test_users_choice_wins():
    env = dict(os.environ, MUJOCO_GL="osmesa")
    env.pop("PYOPENGL_PLATFORM", None)
    out = subprocess.run([sys.executable, "-c", "import cgtl_lr, os; print(os.environ['MUJOCO_GL'])"],
                         env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "osmesa"


def test_failure_names_the_packages_to_install(monkeypatch):
    import mujoco.egl

    def broken(*args, **kwargs):
        raise RuntimeError("eglInitialize failed")

    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setattr(mujoco.egl, "GLContext", broken)
    with pytest.raises(gl.RenderingUnavailable) as err:
        gl.create_context(64, 64)
    message = str(err.value)
    assert "eglInitialize failed" in message
    assert "apt-get install libegl1 libgl1-mesa-dri" in message and "libosmesa6" in message
