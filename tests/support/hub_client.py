"""Run the real Hub clients (huggingface_hub, lerobot, cgtl-dataset) against a test Hub in a
subprocess, configured only by the documented environment variables.

The test side builds the environment (`HubClient.env`) and runs a snippet (`HubClient.run`)
or a console script (`HubClient.script`). The snippet runs in a fresh interpreter with
``emit`` and ``error_of`` of this module imported and the keyword arguments of `run` in
``ARGS``; it reports back by calling ``emit(value)`` once with something JSON can encode.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

TESTS_DIR = Path(__file__).resolve().parents[1]
REPO_ROOT = TESTS_DIR.parent
MARK = "@@hub-client@@ "
PROXY_VARIABLES = ("HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY", "NO_PROXY")
PRELUDE = "import json, sys\nfrom support.hub_client import emit, error_of\nARGS = json.loads(sys.argv[1])\n"


def emit(value: Any) -> None:
    """Client side: hand `value` back to the test."""
    print(MARK + json.dumps(value, default=str), flush=True)


def error_of(call, *args, **kwargs) -> dict[str, Any] | None:
    """Client side: None if ``call(*args, **kwargs)`` returns, else what it raised:
    ``{"types": the exception's class names (its MRO), "status": HTTP status or None,
    "message": str(exc), "cause": {...} of its __cause__ or None}``."""
    try:
        call(*args, **kwargs)
    except Exception as exc:  # the test asserts on the class names
        return _describe(exc)
    return None


def _describe(exc: BaseException | None) -> dict[str, Any] | None:
    if exc is None:
        return None
    response = getattr(exc, "response", None)
    return {"types": [cls.__name__ for cls in type(exc).__mro__],
            "status": getattr(response, "status_code", None), "message": str(exc),
            "cause": _describe(exc.__cause__)}


@dataclasses.dataclass
class HubClient:
    """How a subprocess reaches the Hub at `endpoint`: HF_HOME `home`, token `token`."""

    endpoint: str
    home: Path
    token: str | None = None

    def env(self, **overrides: str | None) -> dict[str, str]:
        """This process's environment without any Hub or proxy variable, plus the client's; an
        override of None removes the variable.

        The proxy variables send every request for a host other than the loopback one to the
        hub, which refuses it: a client cannot reach the internet (huggingface_hub's
        ``RepoCard.validate``, for one, posts to https://huggingface.co whatever HF_ENDPOINT says).
        """
        env = {k: v for k, v in os.environ.items()
               if not k.upper().startswith(("HF_", "HUGGING_FACE_", "HUGGINGFACE_"))
               and k.upper() not in PROXY_VARIABLES}
        env.update({name: self.endpoint for name in PROXY_VARIABLES if name != "NO_PROXY"})
        env.update({
            "NO_PROXY": "127.0.0.1,localhost,::1",
            "HF_ENDPOINT": self.endpoint, "HF_HOME": str(self.home), "HF_HUB_OFFLINE": "0",
            "HF_HUB_DISABLE_XET": "1", "HF_HUB_DISABLE_TELEMETRY": "1",
            "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), str(TESTS_DIR)]),
            "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
        })
        if self.token:
            env["HF_TOKEN"] = self.token
        for name, value in overrides.items():
            if value is None:
                env.pop(name, None)
            else:
                env[name] = value
        return env

    def run(self, code: str, *, env: dict[str, str] | None = None, timeout: float = 300,
            **args: Any) -> Any:
        """Run the snippet `code` with ``ARGS = args``; return what it emitted."""
        argv = [sys.executable, "-c", PRELUDE + textwrap.dedent(code), json.dumps(args, default=str)]
        proc = subprocess.run(argv, env=env or self.env(), capture_output=True, text=True,
                              timeout=timeout, cwd=self.home.parent)
        assert proc.returncode == 0, f"client snippet failed ({proc.returncode}):\n{proc.stderr[-6000:]}"
        values = [json.loads(line[len(MARK):]) for line in proc.stdout.splitlines() if line.startswith(MARK)]
        assert len(values) == 1, f"the snippet must emit once; stdout:\n{proc.stdout[-3000:]}"
        return values[0]

    def script(self, name: str, *argv: str, env: dict[str, str] | None = None,
               timeout: float = 300) -> subprocess.CompletedProcess:
        """Run the console script `name` (installed next to this interpreter) with `argv`."""
        path = Path(sys.executable).parent / name
        assert path.is_file(), f"{name} is not installed next to {sys.executable} (pip install -e .)"
        return subprocess.run([str(path), *argv], env=env or self.env(), capture_output=True,
                              text=True, timeout=timeout, cwd=self.home.parent)
