"""Repository storage of the test Hub: content-addressed blobs, git-like commits, refs, LFS.

Everything is plain files under ``root``, so a hub survives a restart::

    blobs/<sha256[:2]>/<sha256>             file contents (regular and LFS alike)
    repos/<type>s/<namespace>/<name>/
        repo.json                           mutable state: visibility, branches, tags
        commits/<commit-id>.json            immutable snapshots: id, parent, message, date and
                                            the full mapping path -> {sha256, size, lfs, oid}
    tmp/                                    staging area for uploads (renamed into blobs/)
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
import secrets
import shutil
import tempfile
import threading
import uuid
from collections.abc import Iterable, Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from .plumbing import ApiError

REPO_TYPES = ("model", "dataset", "space")
PLURAL_TO_TYPE = {f"{repo_type}s": repo_type for repo_type in REPO_TYPES}
URL_PREFIX = {"model": "", "dataset": "datasets/", "space": "spaces/"}
DEFAULT_BRANCH = "main"
#: Files of at least this many bytes are uploaded through Git LFS ...
LFS_THRESHOLD = 1024 * 1024
#: ... and files with these extensions whatever their size.
LFS_EXTENSIONS = frozenset({
    ".arrow", ".avi", ".bin", ".ckpt", ".gz", ".h5", ".hdf5", ".jpeg", ".jpg", ".mkv", ".mp4",
    ".npy", ".npz", ".onnx", ".parquet", ".pkl", ".png", ".pt", ".pth", ".safetensors", ".tar",
    ".webm", ".webp", ".zip",
})
NAME_RE = re.compile(r"^[A-Za-z0-9](?:[A-Za-z0-9._-]{0,94}[A-Za-z0-9])?$")
SHA1_RE = re.compile(r"^[0-9a-f]{40}$")
SHA256_RE = re.compile(r"^[0-9a-f]{64}$")
# The initial commit of every repo holds this file, as on the Hub (it only documents intent:
# the upload mode is decided by the hub's own settings).
INITIAL_GITATTRIBUTES = "".join(f"*{ext} filter=lfs diff=lfs merge=lfs -text\n"
                                for ext in sorted(LFS_EXTENSIONS))


def git_blob_oid(data: bytes) -> str:
    """The git object id (sha1 of ``"blob <size>\\0" + data``) of a blob, as the Hub reports it."""
    digest = hashlib.sha1(b"blob %d\0" % len(data))
    digest.update(data)
    return digest.hexdigest()


def now_iso() -> str:
    """Current UTC time in the Hub's format (``2024-01-31T12:34:56.789Z``)."""
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON next to `path` and rename it into place, so readers never see half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True), encoding="utf-8")
    os.replace(tmp, path)


def repo_not_found(repo_type: str, repo_id: str, status: int = 404) -> ApiError:
    return ApiError(status, f"Repository not found: {repo_type} '{repo_id}'", code="RepoNotFound")


def revision_not_found(revision: str) -> ApiError:
    return ApiError(404, f"Invalid rev id: {revision}", code="RevisionNotFound")


def entry_not_found(path: str, commit: str, message: str | None = None) -> ApiError:
    return ApiError(404, message or f"Entry not found: '{path}'", code="EntryNotFound",
                    headers={"X-Repo-Commit": commit})


def validate_repo_path(path: Any) -> str:
    """Check a path inside a repository (no absolute paths, no ``..``, no ``.git``)."""
    if not isinstance(path, str) or not path or path.startswith("/") or "\\" in path or "\0" in path:
        raise ApiError(400, f"Invalid path in repository: {path!r}")
    if any(part in ("", ".", "..", ".git") for part in path.split("/")):
        raise ApiError(400, f"Invalid path in repository: {path!r}")
    return path


@dataclasses.dataclass(frozen=True)
class FileInfo:
    """A file of a commit, as stored by the hub."""

    path: str
    size: int
    sha256: str
    lfs: bool  #: stored as a Git-LFS object (True) or as a regular git blob (False)
    oid: str  #: git object id (of the LFS pointer for LFS files), the Hub's ``blobId``


class RepoStore:
    """Repositories, commits and blobs under `root`. Hold `lock` around read-modify-write."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root).resolve()
        self.lock = threading.RLock()
        self._commit_cache: dict[tuple[str, str, str], dict[str, Any]] = {}
        self._pending_uploads: dict[str, tuple[str, int]] = {}  # upload id -> (sha256, size)
        self._received: list[str] = []
        for sub in ("blobs", "repos", "tmp"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    # -- repositories ----------------------------------------------------------------------

    def _repo_dir(self, repo_type: str, repo_id: str) -> Path:
        namespace, name = repo_id.split("/")
        return self.root / "repos" / f"{repo_type}s" / namespace / name

    def load_meta(self, repo_type: str, repo_id: str) -> dict[str, Any]:
        parts = repo_id.split("/")
        if repo_type not in REPO_TYPES or len(parts) != 2 or not all(NAME_RE.match(p) for p in parts):
            raise repo_not_found(repo_type, repo_id)
        try:
            return json.loads((self._repo_dir(repo_type, repo_id) / "repo.json").read_text("utf-8"))
        except FileNotFoundError:
            raise repo_not_found(repo_type, repo_id) from None

    def save_meta(self, meta: dict[str, Any]) -> None:
        write_json_atomic(self._repo_dir(meta["type"], meta["id"]) / "repo.json", meta)

    def exists(self, repo_id: str, repo_type: str = "dataset") -> bool:
        try:
            self.load_meta(repo_type, repo_id)
        except ApiError:
            return False
        return True

    def create(self, repo_type: str, repo_id: str, private: bool) -> bool:
        """Create a repo whose first commit holds .gitattributes; False if it exists already."""
        with self.lock:
            if (self._repo_dir(repo_type, repo_id) / "repo.json").is_file():
                return False
            meta = {"id": repo_id, "type": repo_type, "private": private, "gated": False,
                    "createdAt": now_iso(), "branches": {}, "tags": {}}
            files = {".gitattributes": self.regular_entry(INITIAL_GITATTRIBUTES.encode())}
            initial = self.write_commit(meta, None, files, "initial commit", "", "system")
            meta["branches"][DEFAULT_BRANCH] = initial["id"]
            self.save_meta(meta)
        return True

    def delete(self, repo_type: str, repo_id: str) -> None:
        with self.lock:
            self.load_meta(repo_type, repo_id)
            shutil.rmtree(self._repo_dir(repo_type, repo_id))
            for key in [key for key in self._commit_cache if key[:2] == (repo_type, repo_id)]:
                del self._commit_cache[key]

    # -- commits ---------------------------------------------------------------------------

    def commit(self, repo_type: str, repo_id: str, sha: str) -> dict[str, Any]:
        key = (repo_type, repo_id, sha)
        commit = self._commit_cache.get(key)
        if commit is None:
            path = self._repo_dir(repo_type, repo_id) / "commits" / f"{sha}.json"
            commit = json.loads(path.read_text("utf-8"))
            self._commit_cache[key] = commit
        return commit

    def write_commit(self, meta: dict[str, Any], parent: str | None, files: dict[str, dict[str, Any]],
                     message: str, description: str, author: str) -> dict[str, Any]:
        date = now_iso()
        identity = json.dumps({"parent": parent, "files": files, "message": message, "date": date,
                               "nonce": uuid.uuid4().hex}, sort_keys=True)
        sha = hashlib.sha1(identity.encode("utf-8")).hexdigest()
        commit = {"id": sha, "parent": parent, "message": message, "description": description,
                  "author": author, "date": date, "files": files}
        write_json_atomic(self._repo_dir(meta["type"], meta["id"]) / "commits" / f"{sha}.json", commit)
        return commit

    def history(self, repo_type: str, repo_id: str, sha: str | None) -> Iterator[dict[str, Any]]:
        """The commits reachable from `sha`, newest first."""
        while sha is not None:
            commit = self.commit(repo_type, repo_id, sha)
            yield commit
            sha = commit["parent"]

    # -- revisions -------------------------------------------------------------------------

    def resolve(self, meta: dict[str, Any], revision: str) -> str:
        """Commit id of a branch, tag, ``refs/heads/*``, ``refs/tags/*`` or full commit id."""
        branches, tags = meta["branches"], meta["tags"]
        branch, tag = revision.removeprefix("refs/heads/"), revision.removeprefix("refs/tags/")
        if revision in branches:
            return branches[revision]
        if revision in tags:
            return tags[revision]["commit"]
        if branch != revision and branch in branches:
            return branches[branch]
        if tag != revision and tag in tags:
            return tags[tag]["commit"]
        commit_file = self._repo_dir(meta["type"], meta["id"]) / "commits" / f"{revision}.json"
        if SHA1_RE.match(revision) and commit_file.is_file():
            return revision
        raise revision_not_found(revision)

    @staticmethod
    def branch_for_write(meta: dict[str, Any], revision: str) -> str:
        branch = revision.removeprefix("refs/heads/")
        if branch in meta["branches"]:
            return branch
        if branch in meta["tags"] or SHA1_RE.match(branch):
            raise ApiError(400, f"Cannot commit to '{revision}': only branches can receive commits")
        raise revision_not_found(revision)

    # -- blobs -----------------------------------------------------------------------------

    def blob_path(self, sha256: str) -> Path:
        return self.root / "blobs" / sha256[:2] / sha256

    def blob_size(self, sha256: str) -> int | None:
        try:
            return self.blob_path(sha256).stat().st_size
        except FileNotFoundError:
            return None

    def regular_entry(self, data: bytes) -> dict[str, Any]:
        sha256 = hashlib.sha256(data).hexdigest()
        target = self.blob_path(sha256)
        if not target.is_file():
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.root / "tmp" / f"{sha256}.{uuid.uuid4().hex}"
            tmp.write_bytes(data)
            os.replace(tmp, target)
        return {"sha256": sha256, "size": len(data), "lfs": False, "oid": git_blob_oid(data)}

    @staticmethod
    def lfs_entry(sha256: str, size: int) -> dict[str, Any]:
        pointer = f"version https://git-lfs.github.com/spec/v1\noid sha256:{sha256}\nsize {size}\n".encode()
        return {"sha256": sha256, "size": size, "lfs": True, "oid": git_blob_oid(pointer),
                "pointerSize": len(pointer)}

    # -- LFS uploads -----------------------------------------------------------------------

    def open_upload(self, sha256: str, size: int) -> str:
        """An id for the upload URL of one LFS object (a one-time capability)."""
        upload_id = secrets.token_urlsafe(18)
        with self.lock:
            self._pending_uploads[upload_id] = (sha256, size)
        return upload_id

    def pending_upload(self, upload_id: str) -> tuple[str, int] | None:
        with self.lock:
            return self._pending_uploads.get(upload_id)

    def close_upload(self, upload_id: str) -> None:
        with self.lock:
            self._pending_uploads.pop(upload_id, None)

    def receive_lfs(self, sha256: str, size: int, chunks: Iterable[bytes]) -> None:
        """Stream an LFS object into the blob store, checking its size and sha256."""
        digest, received = hashlib.sha256(), 0
        fd, tmp_name = tempfile.mkstemp(dir=self.root / "tmp", prefix=f"{sha256}.")
        tmp = Path(tmp_name)
        try:
            with os.fdopen(fd, "wb") as out:
                for chunk in chunks:
                    digest.update(chunk)
                    received += len(chunk)
                    out.write(chunk)
            if received != size:
                raise ApiError(400, f"LFS object size mismatch: expected {size} bytes, received {received}")
            if digest.hexdigest() != sha256:
                raise ApiError(400, f"LFS object sha256 mismatch: expected {sha256}, "
                                    f"received {digest.hexdigest()}")
            target = self.blob_path(sha256)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)
        with self.lock:
            self._received.append(sha256)

    @property
    def lfs_uploads(self) -> list[str]:
        """sha256 of every LFS object received through an upload URL, in order."""
        with self.lock:
            return list(self._received)

    # -- introspection for tests -----------------------------------------------------------

    def repo_state(self, repo_id: str, repo_type: str = "dataset") -> dict[str, Any]:
        """``{"private", "gated", "branches": {name: sha}, "tags": {name: sha}, ...}``."""
        meta = self.load_meta(repo_type, repo_id)
        return {"id": meta["id"], "type": meta["type"], "private": meta["private"],
                "gated": meta["gated"], "createdAt": meta["createdAt"],
                "branches": dict(meta["branches"]),
                "tags": {name: tag["commit"] for name, tag in meta["tags"].items()}}

    def resolve_revision(self, repo_id: str, revision: str = DEFAULT_BRANCH,
                         repo_type: str = "dataset") -> str:
        """Commit id a branch, tag or commit id points to (raises `KeyError` if unknown)."""
        try:
            return self.resolve(self.load_meta(repo_type, repo_id), revision)
        except ApiError as exc:
            raise KeyError(exc.message) from None

    def list_files(self, repo_id: str, revision: str = DEFAULT_BRANCH,
                   repo_type: str = "dataset") -> dict[str, FileInfo]:
        """Files of the repo at `revision`, by path."""
        sha = self.resolve_revision(repo_id, revision, repo_type)
        files = self.commit(repo_type, repo_id, sha)["files"]
        return {path: FileInfo(path, e["size"], e["sha256"], e["lfs"], e["oid"])
                for path, e in sorted(files.items())}

    def read_file(self, repo_id: str, path: str, revision: str = DEFAULT_BRANCH,
                  repo_type: str = "dataset") -> bytes:
        """Content of `path` at `revision` (raises `KeyError` if missing)."""
        return self.blob_path(self.list_files(repo_id, revision, repo_type)[path].sha256).read_bytes()

    def commit_history(self, repo_id: str, revision: str = DEFAULT_BRANCH,
                       repo_type: str = "dataset") -> list[dict[str, Any]]:
        """Commits reachable from `revision`, newest first: ``{"id", "parent", "message", ...}``."""
        sha = self.resolve_revision(repo_id, revision, repo_type)
        return [{key: c[key] for key in ("id", "parent", "message", "description", "date")}
                for c in self.history(repo_type, repo_id, sha)]
