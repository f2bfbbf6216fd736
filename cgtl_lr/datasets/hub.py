"""Publish a recorded dataset to a Hugging Face Hub and fetch it back, through lerobot.

`push` uploads with `LeRobotDataset.push_to_hub` (repo creation, LFS uploads, the dataset
card, the codebase-version tag) and adds an optional tag of the user's; `pull` downloads a
snapshot at a branch, tag or commit with `LeRobotDataset(repo_id, root, revision)`. The
token comes from the usual places (HF_TOKEN, `hf auth login`'s file) unless given.
Pushing only reads the local folder: a failed push leaves it exactly as it was.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from cgtl_lr.datasets.schema import load_spec
from cgtl_lr.datasets.validate import validate_dataset


class HubError(RuntimeError):
    """A push or pull did not complete; the message says why (local data is unchanged)."""


@dataclass
class PushResult:
    repo_id: str
    revision: str  # the commit the branch points at after the push
    branch: str
    tags: list[str]


def _client(token: str | None):
    from huggingface_hub import HfApi

    return HfApi(token=token) if token else HfApi()


def push(repo_id: str, root: str | Path, *, branch: str | None = None, tag: str | None = None,
         private: bool = False, token: str | None = None, allow_invalid: bool = False) -> PushResult:
    from huggingface_hub.errors import HfHubHTTPError
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from cgtl_lr.datasets.card import card_description

    root = Path(root)
    problems = validate_dataset(root)
    if problems and not allow_invalid:
        listing = "\n  ".join(str(p) for p in problems)
        raise HubError(f"not pushing {root}: it does not satisfy the dataset contract:\n  {listing}")
    previous = os.environ.get("HF_TOKEN")
    if token:
        os.environ["HF_TOKEN"] = token  # lerobot's push creates its own HfApi()
    try:
        dataset = LeRobotDataset(repo_id, root=root, video_backend="pyav")
        dataset.push_to_hub(branch=branch, private=private, tags=["cgtl", "grasp-throw"],
                            dataset_description=card_description(load_spec()))
        api = _client(token)
        ref = branch or "main"
        tags = ["v3.0"]
        if tag:
            api.create_tag(repo_id, tag=tag, revision=ref, repo_type="dataset", exist_ok=True)
            tags.append(tag)
        sha = api.dataset_info(repo_id, revision=ref).sha
    except HfHubHTTPError as exc:
        raise HubError(f"push of {root} to {repo_id} failed: {_reason(exc)}; the local dataset "
                       f"is unchanged") from exc
    except (OSError, RuntimeError) as exc:
        raise HubError(f"push of {root} to {repo_id} failed: {exc}; the local dataset is "
                       f"unchanged") from exc
    finally:
        if token:
            if previous is None:
                os.environ.pop("HF_TOKEN", None)
            else:
                os.environ["HF_TOKEN"] = previous
    return PushResult(repo_id, sha, branch or "main", tags)


def pull(repo_id: str, root: str | Path, *, revision: str | None = None,
         token: str | None = None) -> Path:
    """Download `repo_id` at `revision` into `root` (which must not hold another dataset)."""
    from huggingface_hub.errors import HfHubHTTPError
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(root)
    if (root / "meta" / "info.json").exists():
        raise HubError(f"pull: {root} already holds a dataset; pull into a new --root (nothing "
                       f"is ever overwritten)")
    fresh = not root.exists()
    previous = os.environ.get("HF_TOKEN")
    if token:
        os.environ["HF_TOKEN"] = token
    try:
        LeRobotDataset(repo_id, root=root, revision=revision or "main", video_backend="pyav")
    except HfHubHTTPError as exc:
        if fresh and root.exists():
            shutil.rmtree(root)  # nothing half-downloaded is left behind
        raise HubError(f"pull of {repo_id}@{revision or 'main'} failed: {_reason(exc)}") from exc
    finally:
        if token:
            if previous is None:
                os.environ.pop("HF_TOKEN", None)
            else:
                os.environ["HF_TOKEN"] = previous
    return root


def _reason(exc) -> str:
    response = getattr(exc, "response", None)
    status = getattr(response, "status_code", None)
    text = str(exc).split("\n")[0]
    return f"HTTP {status}: {text}" if status else text
