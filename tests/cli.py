"""Run the installed console scripts (cgtl-eval, cgtl-dataset, ...) on this checkout's code."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def run_cli(command: str, *args: str, cwd=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """`command args...` in a fresh process, importing this checkout's cgtl_lr."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([str(BIN / command), *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=timeout)


def assert_one_line_error(out: subprocess.CompletedProcess, command: str, *named: str,
                          code: int = 2) -> str:
    """The command failed with `code`, and stderr is one line naming each of `named`."""
    assert out.returncode == code, (out.returncode, out.stderr[-2000:])
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
    lines = [line for line in out.stderr.splitlines() if line.startswith(f"{command}:")]
    assert len(lines) == 1, out.stderr[-2000:]
    for name in named:
        assert name in lines[0], (name, lines[0])
    return lines[0]
