"""Publish a recorded dataset to a Hugging Face Hub and fetch it back, through lerobot.

`push` does what `LeRobotDataset.push_to_hub` does (repo creation, LFS uploads, lerobot's
dataset card, the codebase-version tag) with `HfApi` calls against the configured endpoint
(``HF_ENDPOINT``), and adds an optional tag of the user's. lerobot's own method cannot be
used: its card upload validates the card at https://huggingface.co whatever the endpoint.
`pull` downloads a snapshot at a branch, tag or commit with `LeRobotDataset(repo_id, root,
revision)`. The token comes from the usual places (HF_TOKEN, `hf auth login`'s file) unless
given. Pushing only reads the local folder: a failed push leaves it exactly as it was; a
failed pull removes the folder it created.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from cgtl_lr.datasets.schema import load_spec
from cgtl_lr.datasets.validate import validate_dataset

DEFAULT_BRANCH = "main"  # what `push` writes to and `pull` fetches when not told otherwise
CARD_TAGS = ["cgtl", "grasp-throw"]


class HubError(RuntimeError):
    """A push or pull did not complete; the message says why (local data is unchanged)."""


@dataclass
class PushResult:
    repo_id: str
    revision: str  # the commit the branch points at after the push
    branch: str
    tags: list[str]


def _failures() -> tuple[type[BaseException], ...]:
    """What a Hub call raises when the Hub says no or cannot be reached."""
    import httpx

    return (OSError, RuntimeError, ValueError, httpx.HTTPError)  # HfHubHTTPError is an OSError


def push(repo_id: str, root: str | Path, *, branch: str | None = None, tag: str | None = None,
         private: bool = False, token: str | None = None, allow_invalid: bool = False) -> PushResult:
    from huggingface_hub import HfApi
    from huggingface_hub.errors import RevisionNotFoundError
    from lerobot.datasets.dataset_metadata import CODEBASE_VERSION, LeRobotDatasetMetadata
    from lerobot.datasets.utils import create_lerobot_dataset_card

    from cgtl_lr.datasets.card import card_description

    root = Path(root)
    problems = validate_dataset(root)
    if problems and not allow_invalid:
        listing = "\n  ".join(str(p) for p in problems)
        raise HubError(f"not pushing {root}: it does not satisfy the dataset contract:\n  {listing}")
    api = HfApi(token=token) if token else HfApi()
    ref = branch or DEFAULT_BRANCH
    tags = [CODEBASE_VERSION] + ([tag] if tag else [])
    try:
        meta = LeRobotDatasetMetadata(repo_id, root=root)  # read from the local folder
        api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True)
        if branch:
            api.create_branch(repo_id, branch=branch, repo_type="dataset", exist_ok=True)
        api.upload_folder(repo_id=repo_id, folder_path=root, repo_type="dataset", revision=branch,
                          ignore_patterns=["images/"])
        card = create_lerobot_dataset_card(tags=CARD_TAGS, dataset_info=meta.info,
                                           license="apache-2.0", repo_id=repo_id,
                                           dataset_description=card_description(load_spec()))
        # create_commit validates a README.md's front matter at this endpoint.
        api.upload_file(path_or_fileobj=str(card).encode("utf-8"), path_in_repo="README.md",
                        repo_id=repo_id, repo_type="dataset", revision=branch,
                        commit_message="Upload the dataset card")
        try:  # the codebase-version tag moves to what was just pushed, as lerobot's push does
            api.delete_tag(repo_id, tag=CODEBASE_VERSION, repo_type="dataset")
        except RevisionNotFoundError:
            pass
        api.create_tag(repo_id, tag=CODEBASE_VERSION, revision=ref, repo_type="dataset")
        if tag:
            api.create_tag(repo_id, tag=tag, revision=ref, repo_type="dataset", exist_ok=True)
        sha = api.dataset_info(repo_id, revision=ref).sha
    except _failures() as exc:
        raise HubError(f"push of {root} to {repo_id} failed: {_reason(exc, api.endpoint)}; the "
                       f"local dataset is unchanged") from exc
    return PushResult(repo_id, sha, ref, tags)


def pull(repo_id: str, root: str | Path, *, revision: str | None = None,
         token: str | None = None) -> Path:
    """Download `repo_id` at `revision` (default `DEFAULT_BRANCH`) into `root`, which must not
    hold another dataset. On failure nothing is left behind: `root` is removed if this call
    created it."""
    from huggingface_hub import constants
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(root)
    if (root / "meta" / "info.json").exists():
        raise HubError(f"pull: {root} already holds a dataset; pull into a new --root (nothing "
                       f"is ever overwritten)")
    revision = revision or DEFAULT_BRANCH
    fresh = not root.exists()
    done = False
    try:
        LeRobotDataset(repo_id, root=root, revision=revision, video_backend="pyav", token=token)
        done = True
    except _failures() as exc:
        raise HubError(f"pull of {repo_id}@{revision} failed: "
                       f"{_reason(exc, constants.ENDPOINT)}") from exc
    finally:
        if not done and fresh and root.exists():
            shutil.rmtree(root, ignore_errors=True)  # nothing half-downloaded is left behind
    return root


def _reason(exc: BaseException, endpoint: str) -> str:
    """One line: the endpoint that could not be reached, or the Hub's HTTP status and message."""
    import httpx

    cause, seen = exc, set()
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, httpx.TransportError):
            return f"cannot reach the Hub at {endpoint} ({type(cause).__name__}: {cause})"
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    status = getattr(getattr(exc, "response", None), "status_code", None)
    text = (getattr(exc, "server_message", None) or str(exc)).strip() or type(exc).__name__
    text = " ".join(text.split("\n")[0].split())  # HfHubHTTPError: what the Hub said, first line
    return f"HTTP {status}: {text}" if status else text
