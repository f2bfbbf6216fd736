"""Where the package finds its configuration folders (recorders/, datasets/, policies/).

They live at the repository root beside `cgtl_lr/` (the package is installed in editable
mode by the README's set-up command). `CGTL_CONFIG_ROOT` points elsewhere when needed.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parent
MODELS_ROOT = PACKAGE_ROOT / "sim" / "models"


def config_root() -> Path:
    env = os.environ.get("CGTL_CONFIG_ROOT")
    return Path(env).expanduser().resolve() if env else PACKAGE_ROOT.parent


def objects_root() -> Path:
    return config_root() / "datasets" / "objects"


def scenes_root() -> Path:
    return config_root() / "recorders" / "scenes"


def policies_root() -> Path:
    return config_root() / "policies"
