"""Fixtures and helpers the Hub test-server tests share (tests/test_hub_server*.py)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from support.hub_client import HubClient
from support.hub_server import LocalHub

TOKEN = "hf_test"
REPO = "tester/demo"
BIG = "videos/observation.images.top/chunk-000/file-000.bin"


@pytest.fixture
def hub(tmp_path):
    with LocalHub(tmp_path / "hub-root") as server:
        yield server


@pytest.fixture
def client(hub, tmp_path):
    return HubClient(hub.endpoint, tmp_path / "hf-home", TOKEN)


def make_folder(root: Path) -> dict[str, bytes]:
    """A small LeRobot-shaped folder: text metadata, a parquet file and a >1 MB binary file."""
    files = {
        "meta/info.json": b'{"codebase_version": "v3.0", "fps": 10}\n',
        "meta/tasks.jsonl": b'{"task_index": 0, "task": "throw"}\n',
        "data/chunk-000/file-000.parquet": b"PAR1" + os.urandom(2048) + b"PAR1",
        BIG: os.urandom(1_500_000),
        "README.md": b"---\nlicense: apache-2.0\n---\n# demo\n",
    }
    for relpath, data in files.items():
        target = root / relpath
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    return files


def local_files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*")
            if p.is_file() and ".cache" not in p.relative_to(root).parts}


PUSH = """
from huggingface_hub import HfApi
api = HfApi()
api.create_repo(ARGS["repo"], repo_type="dataset", private=ARGS.get("private", False))
emit(api.upload_folder(repo_id=ARGS["repo"], repo_type="dataset", folder_path=ARGS["folder"]).oid)
"""


def push_folder(client: HubClient, tmp_path: Path, private: bool = False) -> tuple[dict[str, bytes], str]:
    files = make_folder(tmp_path / "src")
    return files, client.run(PUSH, repo=REPO, folder=tmp_path / "src", private=private)
