"""API routes of the test Hub that move files: preupload, Git-LFS, commits and downloads.

The client's upload path: ``preupload`` decides regular vs LFS per file; LFS content goes
through ``POST /{prefix}{repo}.git/info/lfs/objects/batch`` and a single ``PUT`` to the
returned ``href`` (no ``chunk_size`` header, so the client never uses multipart), then the
``verify`` action; finally ``POST /api/{type}s/{repo}/commit/{rev}`` with an NDJSON body.
"""

from __future__ import annotations

import base64
import json
import os
import re
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

from .api_repos import readable_repo
from .plumbing import ApiError, Request, Response, json_response
from .storage import LFS_EXTENSIONS, LFS_THRESHOLD, SHA256_RE, entry_not_found, validate_repo_path

if TYPE_CHECKING:
    from .server import LocalHub

RANGE_RE = re.compile(r"^\s*bytes\s*=\s*(\d*)\s*-\s*(\d*)\s*$", re.IGNORECASE)


def _upload_mode(path: str, size: int, sample: bytes) -> str:
    # The Hub refuses binary files (a NUL byte in the first 512) as regular git blobs.
    binary = b"\0" in sample
    lfs = size >= LFS_THRESHOLD or os.path.splitext(path)[1].lower() in LFS_EXTENSIONS or binary
    return "lfs" if lfs else "regular"


def _writable_branch(hub: LocalHub, request: Request, repo_type: str, repo_id: str,
                     revision: str) -> tuple[dict[str, Any], str]:
    if request.flag("create_pr"):
        raise ApiError(400, "LocalHub does not support pull requests (create_pr=True)")
    meta = readable_repo(hub, request, repo_type, repo_id)
    return meta, hub.store.branch_for_write(meta, revision)


def preupload(hub: LocalHub, request: Request, repo_type: str, repo_id: str, revision: str) -> Response:
    body = request.json()
    hub.faults.check("preupload")
    meta, branch = _writable_branch(hub, request, repo_type, repo_id, revision)
    head = meta["branches"][branch]
    current = hub.store.commit(repo_type, repo_id, head)["files"]
    answers = []
    for item in body.get("files") or []:
        path = validate_repo_path(item.get("path"))
        try:
            sample = base64.b64decode(item.get("sample") or "")
            size = int(item.get("size", len(sample)))
        except (ValueError, TypeError):
            raise ApiError(400, f"Invalid preupload entry for {path!r}") from None
        answer: dict[str, Any] = {"path": path, "uploadMode": _upload_mode(path, size, sample),
                                  "shouldIgnore": False}
        existing = current.get(path)
        if existing is not None:  # lets the client skip unchanged files
            answer["oid"] = existing["sha256"] if existing["lfs"] else existing["oid"]
        answers.append(answer)
    return json_response({"files": answers, "commitOid": head})


def lfs_batch(hub: LocalHub, request: Request, repo_type: str, repo_id: str) -> Response:
    body = request.json()
    hub.faults.check("lfs_batch")
    readable_repo(hub, request, repo_type, repo_id)
    if body.get("operation") != "upload":
        raise ApiError(422, "LocalHub's LFS batch API supports only the 'upload' operation")
    objects = []
    for item in body.get("objects") or []:
        oid, size = item.get("oid"), item.get("size")
        if not isinstance(oid, str) or not SHA256_RE.match(oid) or not isinstance(size, int) or size < 0:
            objects.append({"oid": str(oid), "size": size if isinstance(size, int) else 0,
                            "error": {"code": 422, "message": "Invalid oid or size"}})
            continue
        if hub.store.blob_size(oid) == size:
            objects.append({"oid": oid, "size": size})  # already stored: no actions, no upload
            continue
        upload_id = hub.store.open_upload(oid, size)
        base = f"{hub.endpoint}/_localhub/lfs"
        objects.append({"oid": oid, "size": size, "authenticated": True, "actions": {
            # No "chunk_size" header: the client then uploads with one plain PUT.
            "upload": {"href": f"{base}/upload/{upload_id}", "header": {}},
            "verify": {"href": f"{base}/verify/{upload_id}", "header": {}},
        }})
    return json_response({"transfer": "basic", "objects": objects, "hash_algo": "sha256"},
                         headers={"Content-Type": "application/vnd.git-lfs+json"})


def lfs_upload(hub: LocalHub, request: Request, upload_id: str) -> Response:
    hub.faults.check("lfs_upload")
    pending = hub.store.pending_upload(upload_id)
    if pending is None:
        raise ApiError(404, "Unknown or expired LFS upload URL")
    hub.store.receive_lfs(*pending, request.iter_body())
    return Response(status=200)


def lfs_verify(hub: LocalHub, request: Request, upload_id: str) -> Response:
    body = request.json()
    hub.faults.check("lfs_verify")
    pending = hub.store.pending_upload(upload_id)
    if pending is None:
        raise ApiError(404, "Unknown or expired LFS verify URL")
    oid, size = pending
    if body.get("oid") != oid or body.get("size") != size:
        raise ApiError(422, "LFS verify request does not match the uploaded object")
    if hub.store.blob_size(oid) != size:
        raise ApiError(404, f"LFS object {oid} was not uploaded")
    hub.store.close_upload(upload_id)
    return json_response({"message": "Object verified"})


def create_commit(hub: LocalHub, request: Request, repo_type: str, repo_id: str, revision: str) -> Response:
    raw = request.body()
    hub.faults.check("commit")
    try:
        lines = [json.loads(line) for line in raw.decode("utf-8").splitlines() if line.strip()]
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ApiError(400, f"Commit payload is not valid NDJSON: {exc}") from None
    if not lines or lines[0].get("key") != "header":
        raise ApiError(400, "Commit payload must start with a 'header' line")
    header = lines[0].get("value") or {}
    summary = str(header.get("summary") or "").strip()
    if not summary:
        raise ApiError(400, "Commit summary (message) must not be empty")
    store = hub.store
    with store.lock:
        meta, branch = _writable_branch(hub, request, repo_type, repo_id, revision)
        head = meta["branches"][branch]
        parent_commit = header.get("parentCommit")
        if parent_commit is not None and parent_commit != head:
            raise ApiError(412, "A commit has happened since. Please refresh and try again.")
        files = dict(store.commit(repo_type, repo_id, head)["files"])
        for line in lines[1:]:
            _apply_operation(hub, files, line.get("key"), line.get("value") or {}, head)
        author = hub.username if request.token is not None else "anonymous"
        commit = store.write_commit(meta, head, files, summary, str(header.get("description") or ""), author)
        meta["branches"][branch] = commit["id"]
        store.save_meta(meta)
    return json_response({"success": True, "commitOid": commit["id"],
                          "commitUrl": f"{hub.repo_url(repo_id, repo_type)}/commit/{commit['id']}",
                          "hookOutput": "", "pullRequestUrl": None})


def _apply_operation(hub: LocalHub, files: dict[str, dict[str, Any]], key: Any, value: dict[str, Any],
                     head: str) -> None:
    if key == "file":
        path = validate_repo_path(value.get("path"))
        content = value.get("content") or ""
        if value.get("encoding", "base64") == "base64":
            try:
                data = base64.b64decode(content, validate=True)
            except ValueError:
                raise ApiError(400, f"Invalid base64 content for {path!r}") from None
        else:
            data = str(content).encode("utf-8")
        files[path] = hub.store.regular_entry(data)
    elif key == "lfsFile":
        path = validate_repo_path(value.get("path"))
        oid = value.get("oid")
        if value.get("algo", "sha256") != "sha256" or not isinstance(oid, str) or not SHA256_RE.match(oid):
            raise ApiError(400, f"Invalid LFS pointer for {path!r}")
        stored = hub.store.blob_size(oid)
        if stored is None:
            raise ApiError(422, f"LFS object {oid} for {path!r} was never uploaded")
        if value.get("size") is not None and value["size"] != stored:
            raise ApiError(422, f"LFS object {oid} has {stored} bytes, commit says {value['size']}")
        files[path] = hub.store.lfs_entry(oid, stored)
    elif key == "deletedFile":
        path = validate_repo_path(value.get("path"))
        if files.pop(path, None) is None:
            raise entry_not_found(path, head, f"A file with this name doesn't exist: '{path}'")
    elif key == "deletedFolder":
        folder = validate_repo_path(str(value.get("path") or "").strip("/"))
        doomed = [path for path in files if path.startswith(folder + "/")]
        if not doomed:
            raise entry_not_found(folder, head, f"A folder with this name doesn't exist: '{folder}'")
        for path in doomed:
            del files[path]
    else:
        raise ApiError(400, f"Unknown commit operation {key!r}")


def resolve_file(hub: LocalHub, request: Request, repo_type: str, repo_id: str, revision: str,
                 path: str) -> Response:
    """``GET|HEAD /{prefix}{repo}/resolve/{revision}/{path}``, with single byte ranges."""
    hub.faults.check("resolve")
    sha = hub.store.resolve(readable_repo(hub, request, repo_type, repo_id), revision)
    entry = hub.store.commit(repo_type, repo_id, sha)["files"].get(path)
    if entry is None:
        raise entry_not_found(path, sha)
    size = entry["size"]
    basename = quote(path.rsplit("/", 1)[-1])
    headers = {"X-Repo-Commit": sha, "ETag": f'"{entry["oid"]}"', "Accept-Ranges": "bytes",
               "Content-Type": "application/octet-stream",
               "Content-Disposition": f"inline; filename*=UTF-8''{basename}; filename=\"{basename}\";"}
    if entry["lfs"]:
        headers["X-Linked-Etag"] = f'"{entry["sha256"]}"'
        headers["X-Linked-Size"] = str(size)
    start, length, status = 0, size, 200
    range_header = request.headers.get("Range")
    if range_header:
        match = RANGE_RE.match(range_header)
        first, last = (match.group(1), match.group(2)) if match else ("", "")
        if first:
            start = int(first)
            end = min(int(last), size - 1) if last else size - 1
        elif last:  # suffix range: the last N bytes
            start, end = max(size - int(last), 0), size - 1
        else:
            start, end = 0, -1
        if not match or start >= size or end < start:
            raise ApiError(416, f"Range not satisfiable: {range_header}",
                           headers={"Content-Range": f"bytes */{size}"})
        length, status = end - start + 1, 206
        headers["Content-Range"] = f"bytes {start}-{end}/{size}"
    return Response(status=status, headers=headers, file=hub.store.blob_path(entry["sha256"]),
                    offset=start, length=length)
