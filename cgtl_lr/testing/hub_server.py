"""A local Hugging Face Hub protocol server for tests.

`LocalHub` speaks the subset of the Hub's HTTP protocol that the real ``huggingface_hub``
client (1.x) uses to create repositories, push commits (regular and Git-LFS files), manage
branches and tags, list trees and download files. Tests start it on a free loopback port and
point the client at it with `point_huggingface_hub_at`, so that the *real* client code -- and
lerobot's Hub helpers built on it -- run end to end without touching the internet::

    with LocalHub(tmp_path / "hub") as hub, point_huggingface_hub_at(hub.endpoint, token="hf_test"):
        api = HfApi(endpoint=hub.endpoint, token="hf_test")
        api.create_repo("user/ds", repo_type="dataset")
        api.upload_folder(repo_id="user/ds", repo_type="dataset", folder_path=local_dir)
        snapshot_download("user/ds", repo_type="dataset", local_dir=other_dir, endpoint=hub.endpoint)

The server module itself is stdlib-only; `point_huggingface_hub_at` imports ``huggingface_hub``
(and ``httpx``, its HTTP library) lazily.

Storage layout under ``root`` (everything is plain files, so a hub survives a restart)::

    blobs/<sha256[:2]>/<sha256>             file contents, content-addressed (regular and LFS alike)
    repos/<type>s/<namespace>/<name>/
        repo.json                           mutable state: visibility, branches, tags
        commits/<commit-id>.json            immutable snapshots: id, parent, message, date and
                                            the full mapping path -> {sha256, size, lfs, oid}
    tmp/                                    staging area for uploads (renamed into blobs/)

Protocol notes (what the client turned out to need):

* Every error is a JSON body ``{"error": "..."}`` plus the ``X-Error-Code`` header the client
  maps to its exception classes: ``RepoNotFound`` -> `RepositoryNotFoundError`,
  ``RevisionNotFound`` -> `RevisionNotFoundError`, ``EntryNotFound`` -> `RemoteEntryNotFoundError`
  (an `EntryNotFoundError`). 400 becomes `BadRequestError`, anything else `HfHubHTTPError`.
* Xet: the client decides *client side*. With the ``hf_xet`` package installed (it is, in our
  venv) and ``HF_HUB_DISABLE_XET`` unset, `upload_folder`/`create_commit` always take the Xet
  path (a CAS protocol this server does not implement) and never call the LFS batch API.
  Nothing in a server response can switch that off, so `point_huggingface_hub_at` sets
  ``constants.HF_HUB_DISABLE_XET = True``. Downloads only use Xet when a response carries
  ``X-Xet-Hash`` / a ``xet-auth`` link or a tree entry has ``xetHash``; this server never sends
  any of them. The ``xet-*-token`` routes answer 501 with an explanation.
* Uploads: ``preupload`` decides regular vs LFS per file; LFS content goes through
  ``POST /{prefix}{repo}.git/info/lfs/objects/batch`` and a single ``PUT`` to the returned
  ``href`` (no ``chunk_size`` header, so the client never uses multipart), then the ``verify``
  action; finally ``POST /api/{type}s/{repo}/commit/{rev}`` with an NDJSON body.
* The client retries (1 s, 2 s, 4 s, 8 s, 8 s back-off) on 408/429/500/502/503/504 for
  preupload, LFS batch/upload/verify and tree pagination, but not for the commit call. The fault
  switches below therefore use 500 for commits and 507 (not retried) for LFS uploads.
* ``HfApi.create_commit`` and ``RepoCard.push_to_hub`` validate README.md front matter through
  ``/api/validate-yaml``; ``RepoCard.validate`` hard-codes ``https://huggingface.co``, which is
  why `point_huggingface_hub_at` reroutes that host to the local server.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import dataclasses
import hashlib
import ipaddress
import json
import os
import re
import secrets
import shutil
import socket
import socketserver
import sys
import tempfile
import threading
import traceback
import uuid
from collections.abc import Iterable, Iterator
from datetime import datetime, timezone
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, quote, unquote, urlencode, urlsplit

__all__ = [
    "DEFAULT_LFS_EXTENSIONS",
    "DEFAULT_LFS_THRESHOLD",
    "FAULT_OPERATIONS",
    "FileInfo",
    "HubClientEnv",
    "LocalHub",
    "RequestRecord",
    "git_blob_oid",
    "main",
    "point_huggingface_hub_at",
]

REPO_TYPES = ("model", "dataset", "space")
_PLURAL_TO_TYPE = {f"{repo_type}s": repo_type for repo_type in REPO_TYPES}
_URL_PREFIX = {"model": "", "dataset": "datasets/", "space": "spaces/"}
DEFAULT_BRANCH = "main"

#: Files of at least this many bytes are uploaded through Git LFS.
DEFAULT_LFS_THRESHOLD = 1024 * 1024
#: Files with these extensions always go through Git LFS, whatever their size.
DEFAULT_LFS_EXTENSIONS = frozenset(
    {
        ".arrow", ".avi", ".bin", ".ckpt", ".gz", ".h5", ".hdf5", ".jpeg", ".jpg", ".mkv", ".mp4",
        ".npy", ".npz", ".onnx", ".parquet", ".pkl", ".png", ".pt", ".pth", ".safetensors", ".tar",
        ".webm", ".webp", ".zip",
    }
)  # fmt: skip

#: Operation names accepted by `LocalHub.inject_fault`.
FAULT_OPERATIONS = frozenset(
    {
        "whoami", "validate_yaml", "create_repo", "delete_repo", "settings", "repo_info", "refs",
        "tree", "paths_info", "commits", "preupload", "lfs_batch", "lfs_upload", "lfs_verify",
        "commit", "branch", "tag", "resolve",
    }
)  # fmt: skip

_NAME_RE = re.compile(r"^[A-Za-z0-9](?:[A-Za-z0-9._-]{0,94}[A-Za-z0-9])?$")
_REF_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._/-]{0,254}$")
_SHA1_RE = re.compile(r"^[0-9a-f]{40}$")
_SHA256_RE = re.compile(r"^[0-9a-f]{64}$")
_RANGE_RE = re.compile(r"^\s*bytes\s*=\s*(\d*)\s*-\s*(\d*)\s*$", re.IGNORECASE)
_CHUNK = 1024 * 1024

# The initial commit of every repo holds this file, as on the Hub. The patterns only document
# intent: the upload mode is decided by LocalHub's own settings, not by this file.
_INITIAL_GITATTRIBUTES = "".join(
    f"*{ext} filter=lfs diff=lfs merge=lfs -text\n" for ext in sorted(DEFAULT_LFS_EXTENSIONS)
)


# ----------------------------------------------------------------------------------------------
# Small helpers
# ----------------------------------------------------------------------------------------------


def git_blob_oid(data: bytes) -> str:
    """The git object id (sha1 of ``"blob <size>\\0" + data``) of a blob, as the Hub reports it."""
    digest = hashlib.sha1(b"blob %d\0" % len(data))
    digest.update(data)
    return digest.hexdigest()


def _lfs_pointer(sha256: str, size: int) -> bytes:
    """The Git-LFS pointer file that stands in the git tree for an LFS object."""
    return f"version https://git-lfs.github.com/spec/v1\noid sha256:{sha256}\nsize {size}\n".encode()


def _now_iso() -> str:
    """Current UTC time in the Hub's format (``2024-01-31T12:34:56.789Z``)."""
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


def _header_safe(text: str) -> str:
    """Collapse `text` to one printable ASCII line, fit for an HTTP header value."""
    return " ".join(text.encode("ascii", "replace").decode("ascii").split())[:1000]


def _is_truthy(value: str | None) -> bool:
    return value is not None and value.strip().lower() in {"1", "true", "yes", "on"}


def _write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON next to `path` and rename it into place, so readers never see half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True), encoding="utf-8")
    os.replace(tmp, path)


def _loopback_address(host: str) -> str:
    """Return the address to bind for `host`, refusing anything that is not loopback."""
    if host == "localhost":
        return "127.0.0.1"
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(f"LocalHub binds only to loopback addresses; got {host!r}") from None
    if not address.is_loopback:
        raise ValueError(f"LocalHub binds only to loopback addresses; got {host!r}")
    return str(address)


def _validate_repo_path(path: Any) -> str:
    """Check a path inside a repository (no absolute paths, no ``..``, no ``.git``)."""
    if not isinstance(path, str) or not path or path.startswith("/") or "\\" in path or "\0" in path:
        raise HubError(400, f"Invalid path in repository: {path!r}")
    parts = path.split("/")
    if any(part in ("", ".", "..", ".git") for part in parts):
        raise HubError(400, f"Invalid path in repository: {path!r}")
    return path


# ----------------------------------------------------------------------------------------------
# Public records
# ----------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class RequestRecord:
    """One request the server answered (for assertions such as "the LFS batch API was used")."""

    method: str
    path: str  #: the URL path as sent by the client (still percent-encoded), without the query
    status: int
    token: str | None  #: the Bearer token of the ``Authorization`` header, if any


@dataclasses.dataclass(frozen=True)
class FileInfo:
    """A file of a commit, as stored by the server."""

    path: str
    size: int
    sha256: str
    lfs: bool  #: stored as a Git-LFS object (True) or as a regular git blob (False)
    oid: str  #: git object id (of the LFS pointer for LFS files), the Hub's ``blobId``


# ----------------------------------------------------------------------------------------------
# HTTP plumbing
# ----------------------------------------------------------------------------------------------


class HubError(Exception):
    """An error answered in the Hub's shape: JSON ``{"error": ...}`` plus ``X-Error-Code``."""

    def __init__(
        self,
        status: int,
        message: str,
        code: str | None = None,
        headers: dict[str, str] | None = None,
        extra: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.code = code
        self.headers = dict(headers or {})
        self.extra = dict(extra or {})

    def to_response(self) -> _Response:
        headers = {"X-Error-Message": _header_safe(self.message), **self.headers}
        if self.code is not None:
            headers["X-Error-Code"] = self.code
        return _json_response({"error": self.message, **self.extra}, status=self.status, headers=headers)


def _repo_not_found(repo_type: str, repo_id: str, status: int = 404) -> HubError:
    return HubError(status, f"Repository not found: {repo_type} '{repo_id}'", code="RepoNotFound")


def _revision_not_found(revision: str) -> HubError:
    return HubError(404, f"Invalid rev id: {revision}", code="RevisionNotFound")


def _entry_not_found(path: str, commit: str, message: str | None = None) -> HubError:
    return HubError(
        404,
        message or f"Entry not found: '{path}'",
        code="EntryNotFound",
        headers={"X-Repo-Commit": commit},
    )


@dataclasses.dataclass
class _Response:
    """What a route returns: a status, headers and either bytes or a slice of a file."""

    status: int = 200
    body: bytes = b""
    headers: dict[str, str] = dataclasses.field(default_factory=dict)
    file: Path | None = None
    offset: int = 0
    length: int = 0

    @property
    def content_length(self) -> int:
        return self.length if self.file is not None else len(self.body)


def _json_response(data: Any, status: int = 200, headers: dict[str, str] | None = None) -> _Response:
    return _Response(
        status=status,
        body=json.dumps(data).encode("utf-8"),
        headers={"Content-Type": "application/json; charset=utf-8", **(headers or {})},
    )


class _Request:
    """A parsed request. The body is read lazily, so uploads can be streamed to disk."""

    def __init__(self, handler: _Handler, method: str) -> None:
        split = urlsplit(handler.path)
        self.method = method
        self.raw_path = split.path
        self.query = parse_qs(split.query, keep_blank_values=True)
        # Split on the raw '/' first, then percent-decode each segment: revisions and tree paths
        # arrive as single segments with '/' encoded as %2F (e.g. 'refs%2Fconvert%2Fparquet').
        segments = split.path.split("/")[1:]
        while segments and segments[-1] == "":
            segments.pop()
        self.segments = [unquote(segment) for segment in segments]
        self.headers = handler.headers
        scheme, _, credentials = (handler.headers.get("Authorization") or "").partition(" ")
        self.token: str | None = None
        if scheme.lower() == "bearer" and credentials.strip():
            self.token = credentials.strip()
        self._chunks = handler.body_chunks()
        self._body: bytes | None = None

    def iter_body(self) -> Iterator[bytes]:
        yield from self._chunks

    def body(self) -> bytes:
        if self._body is None:
            self._body = b"".join(self._chunks)
        return self._body

    def json(self) -> Any:
        raw = self.body()
        if not raw.strip():
            return {}
        try:
            return json.loads(raw)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise HubError(400, f"Request body is not valid JSON: {exc}") from None

    def drain(self) -> None:
        """Consume what is left of the body so the connection can serve the next request."""
        for _ in self._chunks:
            pass

    def param(self, name: str, default: str | None = None) -> str | None:
        values = self.query.get(name)
        return values[0] if values else default

    def flag(self, name: str) -> bool:
        return _is_truthy(self.param(name))


class _HubHTTPServer(ThreadingHTTPServer):
    """A threading HTTP server that tracks its connections so it can stop without leaking threads."""

    daemon_threads = False  # handler threads are joined by server_close()
    block_on_close = True
    allow_reuse_address = True

    def __init__(self, address: tuple[str, int], hub: LocalHub) -> None:
        self.hub = hub
        self.address_family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        self._connections: set[socket.socket] = set()
        self._connections_lock = threading.Lock()
        super().__init__(address, _Handler)

    def server_bind(self) -> None:
        # HTTPServer.server_bind() does a reverse DNS lookup for server_name; skip it.
        socketserver.TCPServer.server_bind(self)
        self.server_name, self.server_port = self.server_address[:2]

    def process_request(self, request: Any, client_address: Any) -> None:
        with self._connections_lock:
            self._connections.add(request)
        super().process_request(request, client_address)

    def shutdown_request(self, request: Any) -> None:
        with self._connections_lock:
            self._connections.discard(request)
        super().shutdown_request(request)

    def close_open_connections(self) -> None:
        """Unblock handler threads that wait on idle keep-alive connections."""
        with self._connections_lock:
            connections = list(self._connections)
        for connection in connections:
            with contextlib.suppress(OSError):
                connection.shutdown(socket.SHUT_RDWR)

    def handle_error(self, request: Any, client_address: Any) -> None:
        if self.hub.verbose:
            super().handle_error(request, client_address)


class _Handler(BaseHTTPRequestHandler):
    """Turns HTTP requests into `LocalHub._handle` calls; all protocol logic lives in LocalHub."""

    server: _HubHTTPServer
    protocol_version = "HTTP/1.1"  # keep-alive, as the client's connection pool expects
    server_version = "LocalHub/1.0"
    timeout = 30  # seconds an idle keep-alive connection is kept open
    disable_nagle_algorithm = True  # TCP_NODELAY: avoids ~40 ms delayed-ACK stalls per request

    def do_GET(self) -> None:  # noqa: N802 (http.server naming)
        self._serve("GET")

    def do_HEAD(self) -> None:  # noqa: N802
        self._serve("HEAD")

    def do_POST(self) -> None:  # noqa: N802
        self._serve("POST")

    def do_PUT(self) -> None:  # noqa: N802
        self._serve("PUT")

    def do_DELETE(self) -> None:  # noqa: N802
        self._serve("DELETE")

    def body_chunks(self) -> Iterator[bytes]:
        """Yield the request body (Content-Length or chunked transfer encoding)."""
        if "chunked" in (self.headers.get("Transfer-Encoding") or "").lower():
            while True:
                size_line = self.rfile.readline(65537)
                if not size_line:
                    raise ConnectionError("client closed the connection mid-body")
                size = int(size_line.split(b";", 1)[0].strip() or b"0", 16)
                if size == 0:
                    while self.rfile.readline(65537) not in (b"\r\n", b"\n", b""):
                        pass  # trailers
                    return
                remaining = size
                while remaining:
                    data = self.rfile.read(min(_CHUNK, remaining))
                    if not data:
                        raise ConnectionError("client closed the connection mid-body")
                    remaining -= len(data)
                    yield data
                self.rfile.readline(65537)  # CRLF after each chunk
        else:
            try:
                remaining = int(self.headers.get("Content-Length") or 0)
            except ValueError:
                remaining = 0
            while remaining > 0:
                data = self.rfile.read(min(_CHUNK, remaining))
                if not data:
                    raise ConnectionError("client closed the connection mid-body")
                remaining -= len(data)
                yield data

    def _serve(self, method: str) -> None:
        hub = self.server.hub
        request = _Request(self, method)
        try:
            response = hub._handle(request)
            # Record before answering, so the record exists once the client has its response.
            hub._record(RequestRecord(method, request.raw_path, response.status, request.token))
            self._write(response, head_only=method == "HEAD")
        except OSError:  # client went away (reset, broken pipe, timeout)
            self.close_connection = True

    def _write(self, response: _Response, head_only: bool) -> None:
        self.send_response(response.status)
        for name, value in response.headers.items():
            self.send_header(name, value)
        self.send_header("Content-Length", str(response.content_length))
        self.end_headers()
        if head_only:
            return
        if response.file is None:
            self.wfile.write(response.body)
            return
        with open(response.file, "rb") as source:
            source.seek(response.offset)
            remaining = response.length
            while remaining > 0:
                data = source.read(min(_CHUNK, remaining))
                if not data:
                    break
                self.wfile.write(data)
                remaining -= len(data)

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (http.server signature)
        if self.server.hub.verbose:
            sys.stderr.write(f"[LocalHub {self.address_string()}] {format % args}\n")


# ----------------------------------------------------------------------------------------------
# The server
# ----------------------------------------------------------------------------------------------


@dataclasses.dataclass
class _Fault:
    status: int
    message: str
    remaining: int | None  # None: until cleared


class LocalHub:
    """A Hugging Face Hub protocol server on a loopback port, storing repositories under `root`.

    Args:
        root: Directory holding blobs and repositories (created if missing; reused if it holds
            a previous LocalHub's data).
        host: Loopback address to bind (``127.0.0.1``, ``::1`` or ``localhost``); anything
            else raises `ValueError`.
        port: TCP port; 0 picks a free one (see `port` / `endpoint` once started).
        username: Name returned by ``whoami`` and the namespace of repos created without one.
        lfs_threshold: Files of at least this many bytes are uploaded through Git LFS.
        lfs_extensions: Extensions that always go through Git LFS.
        lfs_binary_files: Also send files whose first 512 bytes contain a NUL byte through LFS
            (the Hub refuses binary files as regular git blobs).
        require_token: Answer 401 to any request without a Bearer token (LFS upload URLs are
            exempt: they carry a one-time capability, and the client sends no token there).
        accepted_tokens: If given, tokens outside this set get 401 "Invalid credentials".
        tree_page_size: Page size of the tree and commit listings (``Link: rel="next"``
            pagination, which the client follows).
        verbose: Log every request and handler tracebacks to stderr.

    Use it as a context manager, or call `start` / `stop`. Fault switches: `fail_next_commit`,
    `fail_uploads` and the general `inject_fault`. Introspection: `requests`, `tokens_seen`,
    `lfs_uploads`, `repo_exists`, `repo_state`, `resolve_revision`, `list_files`, `read_file`,
    `commit_history`.
    """

    def __init__(
        self,
        root: str | os.PathLike[str],
        host: str = "127.0.0.1",
        port: int = 0,
        *,
        username: str = "localhub-user",
        lfs_threshold: int = DEFAULT_LFS_THRESHOLD,
        lfs_extensions: Iterable[str] = DEFAULT_LFS_EXTENSIONS,
        lfs_binary_files: bool = True,
        require_token: bool = False,
        accepted_tokens: Iterable[str] | None = None,
        tree_page_size: int = 1000,
        verbose: bool = False,
    ) -> None:
        if not _NAME_RE.match(username):
            raise ValueError(f"Invalid username {username!r}")
        if tree_page_size < 1:
            raise ValueError("tree_page_size must be >= 1")
        self.root = Path(root).resolve()
        self._bind_host = _loopback_address(host)
        self._requested_port = int(port)
        self.username = username
        self.lfs_threshold = int(lfs_threshold)
        self.lfs_extensions = frozenset(ext.lower() for ext in lfs_extensions)
        self.lfs_binary_files = lfs_binary_files
        self.require_token = require_token
        self.accepted_tokens = frozenset(accepted_tokens) if accepted_tokens is not None else None
        self.tree_page_size = tree_page_size
        self.verbose = verbose

        self._lock = threading.RLock()  # guards repo state changes and the in-memory records below
        self._commit_cache: dict[tuple[str, str, str], dict[str, Any]] = {}
        self._pending_lfs: dict[str, tuple[str, int]] = {}  # upload id -> (sha256, size)
        self._lfs_uploads: list[str] = []
        self._requests: list[RequestRecord] = []
        self._tokens: list[str] = []
        self._faults: dict[str, _Fault] = {}
        self._httpd: _HubHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self._endpoint: str | None = None

        for sub in ("blobs", "repos", "tmp"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    # -- lifecycle -------------------------------------------------------------------------

    def start(self) -> LocalHub:
        """Bind the port and serve in a background thread. Returns self."""
        if self._httpd is not None:
            return self
        httpd = _HubHTTPServer((self._bind_host, self._requested_port), self)
        port = httpd.server_address[1]
        host = f"[{self._bind_host}]" if ":" in self._bind_host else self._bind_host
        self._endpoint = f"http://{host}:{port}"
        self._httpd = httpd
        self._thread = threading.Thread(
            target=httpd.serve_forever,
            kwargs={"poll_interval": 0.05},
            name=f"LocalHub-{port}",
            daemon=True,
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving, close every connection and join all server threads."""
        httpd, thread = self._httpd, self._thread
        if httpd is None:
            return
        self._httpd = self._thread = None
        httpd.shutdown()  # ends serve_forever()
        httpd.close_open_connections()  # wakes handlers blocked on idle keep-alive sockets
        httpd.server_close()  # closes the listening socket and joins the handler threads
        if thread is not None:
            thread.join()

    def __enter__(self) -> LocalHub:
        return self.start()

    def __exit__(self, *exc_info: Any) -> None:
        self.stop()

    @property
    def is_running(self) -> bool:
        return self._httpd is not None

    @property
    def endpoint(self) -> str:
        """Base URL, e.g. ``http://127.0.0.1:54321`` (the value for ``HF_ENDPOINT``)."""
        if self._endpoint is None:
            raise RuntimeError("LocalHub is not started")
        return self._endpoint

    @property
    def port(self) -> int:
        return int(self.endpoint.rsplit(":", 1)[1])

    def client_env(self, **kwargs: Any) -> contextlib.AbstractContextManager[HubClientEnv]:
        """Shortcut for ``point_huggingface_hub_at(self.endpoint, **kwargs)``."""
        return point_huggingface_hub_at(self.endpoint, **kwargs)

    def repo_url(self, repo_id: str, repo_type: str = "dataset") -> str:
        """Web URL of a repo, as the Hub spells it (``{endpoint}/datasets/{repo_id}``)."""
        return f"{self.endpoint}/{_URL_PREFIX[repo_type]}{repo_id}"

    # -- records and fault switches ----------------------------------------------------------

    @property
    def requests(self) -> list[RequestRecord]:
        """Every request answered so far, oldest first (a copy)."""
        with self._lock:
            return list(self._requests)

    def clear_requests(self) -> None:
        with self._lock:
            self._requests.clear()

    @property
    def tokens_seen(self) -> list[str]:
        """Distinct Bearer tokens received, in order of first appearance."""
        with self._lock:
            return list(self._tokens)

    @property
    def lfs_uploads(self) -> list[str]:
        """sha256 of every LFS object received through the upload ``href``, in order."""
        with self._lock:
            return list(self._lfs_uploads)

    def inject_fault(
        self, operation: str, *, status: int = 500, message: str | None = None, count: int | None = 1
    ) -> None:
        """Make the next `count` requests of `operation` fail (``count=None``: until cleared).

        `operation` is one of `FAULT_OPERATIONS`. The failure is answered after the request
        body was read and before anything is stored, with ``{"error": message}``. Note that the
        client retries 408/429/5xx with back-off on preupload, lfs_batch, lfs_upload and
        lfs_verify (about 23 s before giving up): use a status such as 507 there.
        """
        if operation not in FAULT_OPERATIONS:
            raise ValueError(f"Unknown operation {operation!r}; expected one of {sorted(FAULT_OPERATIONS)}")
        if count is not None and count < 1:
            raise ValueError("count must be >= 1 or None")
        text = message or f"LocalHub: injected failure of '{operation}' (HTTP {status})"
        with self._lock:
            self._faults[operation] = _Fault(status, text, count)

    def clear_faults(self, operation: str | None = None) -> None:
        with self._lock:
            if operation is None:
                self._faults.clear()
            else:
                self._faults.pop(operation, None)

    def pending_faults(self) -> dict[str, int | None]:
        """Operation -> remaining count (None: permanent) of the faults still armed."""
        with self._lock:
            return {name: fault.remaining for name, fault in self._faults.items()}

    @property
    def fail_next_commit(self) -> bool:
        """True while a one-shot commit failure is armed. Setting it arms (or disarms) HTTP 500
        on the next ``/commit`` call; LFS objects uploaded before it stay in the blob store but
        no branch moves."""
        with self._lock:
            return "commit" in self._faults

    @fail_next_commit.setter
    def fail_next_commit(self, value: bool) -> None:
        if value:
            self.inject_fault("commit", status=500, message="LocalHub: injected commit failure", count=1)
        else:
            self.clear_faults("commit")

    @property
    def fail_uploads(self) -> bool:
        """While True, every LFS object upload and every commit fails with HTTP 507 (a status the
        client does not retry), so no push can change any repository."""
        with self._lock:
            return "lfs_upload" in self._faults

    @fail_uploads.setter
    def fail_uploads(self, value: bool) -> None:
        if value:
            message = "LocalHub: injected upload failure (fail_uploads=True)"
            self.inject_fault("lfs_upload", status=507, message=message, count=None)
            self.inject_fault("commit", status=507, message=message, count=None)
        else:
            self.clear_faults("lfs_upload")
            self.clear_faults("commit")

    # -- introspection for tests -----------------------------------------------------------

    def repo_exists(self, repo_id: str, repo_type: str = "dataset") -> bool:
        try:
            self._load_meta(repo_type, repo_id)
        except HubError:
            return False
        return True

    def repo_state(self, repo_id: str, repo_type: str = "dataset") -> dict[str, Any]:
        """``{"private", "gated", "branches": {name: sha}, "tags": {name: sha}, ...}``."""
        meta = self._load_meta(repo_type, repo_id)
        return {
            "id": meta["id"],
            "type": meta["type"],
            "private": meta["private"],
            "gated": meta["gated"],
            "createdAt": meta["createdAt"],
            "branches": dict(meta["branches"]),
            "tags": {name: tag["commit"] for name, tag in meta["tags"].items()},
        }

    def resolve_revision(self, repo_id: str, revision: str = DEFAULT_BRANCH, repo_type: str = "dataset") -> str:
        """Commit id a branch, tag or commit id points to (raises `KeyError` if unknown)."""
        try:
            return self._resolve(self._load_meta(repo_type, repo_id), revision)
        except HubError as exc:
            raise KeyError(exc.message) from None

    def list_files(
        self, repo_id: str, revision: str = DEFAULT_BRANCH, repo_type: str = "dataset"
    ) -> dict[str, FileInfo]:
        """Files of the repo at `revision`, by path."""
        sha = self.resolve_revision(repo_id, revision, repo_type)
        files = self._commit(repo_type, repo_id, sha)["files"]
        return {
            path: FileInfo(path, entry["size"], entry["sha256"], entry["lfs"], entry["oid"])
            for path, entry in sorted(files.items())
        }

    def read_file(self, repo_id: str, path: str, revision: str = DEFAULT_BRANCH, repo_type: str = "dataset") -> bytes:
        """Content of `path` at `revision` (raises `KeyError` if missing)."""
        entry = self.list_files(repo_id, revision, repo_type)[path]
        return self._blob_path(entry.sha256).read_bytes()

    def commit_history(
        self, repo_id: str, revision: str = DEFAULT_BRANCH, repo_type: str = "dataset"
    ) -> list[dict[str, Any]]:
        """Commits reachable from `revision`, newest first: ``{"id", "parent", "message", "date"}``."""
        sha: str | None = self.resolve_revision(repo_id, revision, repo_type)
        history = []
        while sha is not None:
            commit = self._commit(repo_type, repo_id, sha)
            history.append({key: commit[key] for key in ("id", "parent", "message", "description", "date")})
            sha = commit["parent"]
        return history

    # -- storage -----------------------------------------------------------------------------

    def _repo_dir(self, repo_type: str, repo_id: str) -> Path:
        namespace, name = repo_id.split("/")
        return self.root / "repos" / f"{repo_type}s" / namespace / name

    def _load_meta(self, repo_type: str, repo_id: str) -> dict[str, Any]:
        parts = repo_id.split("/")
        if repo_type not in REPO_TYPES or len(parts) != 2 or not all(_NAME_RE.match(part) for part in parts):
            raise _repo_not_found(repo_type, repo_id)
        try:
            return json.loads((self._repo_dir(repo_type, repo_id) / "repo.json").read_text("utf-8"))
        except FileNotFoundError:
            raise _repo_not_found(repo_type, repo_id) from None

    def _save_meta(self, meta: dict[str, Any]) -> None:
        _write_json_atomic(self._repo_dir(meta["type"], meta["id"]) / "repo.json", meta)

    def _commit(self, repo_type: str, repo_id: str, sha: str) -> dict[str, Any]:
        key = (repo_type, repo_id, sha)
        commit = self._commit_cache.get(key)
        if commit is None:
            path = self._repo_dir(repo_type, repo_id) / "commits" / f"{sha}.json"
            commit = json.loads(path.read_text("utf-8"))
            self._commit_cache[key] = commit
        return commit

    def _has_commit(self, repo_type: str, repo_id: str, sha: str) -> bool:
        return (self._repo_dir(repo_type, repo_id) / "commits" / f"{sha}.json").is_file()

    def _write_commit(
        self,
        meta: dict[str, Any],
        parent: str | None,
        files: dict[str, dict[str, Any]],
        message: str,
        description: str,
        author: str,
    ) -> dict[str, Any]:
        date = _now_iso()
        identity = json.dumps(
            {"parent": parent, "files": files, "message": message, "date": date, "nonce": uuid.uuid4().hex},
            sort_keys=True,
        )
        sha = hashlib.sha1(identity.encode("utf-8")).hexdigest()
        commit = {
            "id": sha,
            "parent": parent,
            "message": message,
            "description": description,
            "author": author,
            "date": date,
            "files": files,
        }
        _write_json_atomic(self._repo_dir(meta["type"], meta["id"]) / "commits" / f"{sha}.json", commit)
        return commit

    def _blob_path(self, sha256: str) -> Path:
        return self.root / "blobs" / sha256[:2] / sha256

    def _store_bytes(self, data: bytes) -> str:
        sha256 = hashlib.sha256(data).hexdigest()
        target = self._blob_path(sha256)
        if not target.is_file():
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.root / "tmp" / f"{sha256}.{uuid.uuid4().hex}"
            tmp.write_bytes(data)
            os.replace(tmp, target)
        return sha256

    def _blob_size(self, sha256: str) -> int | None:
        try:
            return self._blob_path(sha256).stat().st_size
        except FileNotFoundError:
            return None

    def _regular_entry(self, data: bytes) -> dict[str, Any]:
        return {"sha256": self._store_bytes(data), "size": len(data), "lfs": False, "oid": git_blob_oid(data)}

    @staticmethod
    def _lfs_entry(sha256: str, size: int) -> dict[str, Any]:
        pointer = _lfs_pointer(sha256, size)
        return {"sha256": sha256, "size": size, "lfs": True, "oid": git_blob_oid(pointer), "pointerSize": len(pointer)}

    # -- revisions ---------------------------------------------------------------------------

    def _resolve(self, meta: dict[str, Any], revision: str) -> str:
        """Commit id of a branch, tag, ``refs/heads/*``, ``refs/tags/*`` or full commit id."""
        branches, tags = meta["branches"], meta["tags"]
        if revision in branches:
            return branches[revision]
        if revision in tags:
            return tags[revision]["commit"]
        if revision.startswith("refs/heads/") and revision[len("refs/heads/") :] in branches:
            return branches[revision[len("refs/heads/") :]]
        if revision.startswith("refs/tags/") and revision[len("refs/tags/") :] in tags:
            return tags[revision[len("refs/tags/") :]]["commit"]
        if _SHA1_RE.match(revision) and self._has_commit(meta["type"], meta["id"], revision):
            return revision
        raise _revision_not_found(revision)

    @staticmethod
    def _branch_for_write(meta: dict[str, Any], revision: str) -> str:
        branch = revision[len("refs/heads/") :] if revision.startswith("refs/heads/") else revision
        if branch in meta["branches"]:
            return branch
        if branch in meta["tags"] or _SHA1_RE.match(branch):
            raise HubError(400, f"Cannot commit to '{revision}': only branches can receive commits")
        raise _revision_not_found(revision)

    # -- request handling --------------------------------------------------------------------

    def _record(self, record: RequestRecord) -> None:
        with self._lock:
            self._requests.append(record)
            if record.token is not None and record.token not in self._tokens:
                self._tokens.append(record.token)

    def _check_fault(self, operation: str) -> None:
        with self._lock:
            fault = self._faults.get(operation)
            if fault is None:
                return
            if fault.remaining is not None:
                fault.remaining -= 1
                if fault.remaining <= 0:
                    del self._faults[operation]
        raise HubError(fault.status, fault.message)

    def _check_token(self, request: _Request) -> None:
        if request.token is not None and self.accepted_tokens is not None and request.token not in self.accepted_tokens:
            raise HubError(401, "Invalid credentials in Authorization header")
        # Like the Hub, YAML validation is open to anonymous callers (huggingface_hub's
        # RepoCard.validate sends no token).
        if self.require_token and request.token is None and request.raw_path != "/api/validate-yaml":
            raise HubError(401, "Authentication required: this LocalHub was started with require_token=True")

    def _readable_repo(self, request: _Request, repo_type: str, repo_id: str) -> dict[str, Any]:
        meta = self._load_meta(repo_type, repo_id)
        if meta["private"] and request.token is None:
            # What the Hub answers anonymous callers of private repos; maps to RepositoryNotFoundError.
            raise _repo_not_found(repo_type, repo_id, status=401)
        return meta

    def _handle(self, request: _Request) -> _Response:
        try:
            upload = request.segments[:3] == ["_localhub", "lfs", "upload"]
            if not upload:  # upload URLs carry their own capability; the client sends no token
                self._check_token(request)
            response = self._route(request)
        except HubError as exc:
            response = exc.to_response()
        except Exception as exc:  # a bug in this server: answer 500 rather than dropping the connection
            if self.verbose:
                traceback.print_exc()
            response = HubError(500, f"LocalHub internal error: {type(exc).__name__}: {exc}").to_response()
        request.drain()
        response.headers.setdefault("X-Request-Id", uuid.uuid4().hex)
        return response

    def _route(self, request: _Request) -> _Response:
        method, segments = request.method, request.segments
        if segments[:1] == ["api"]:
            rest = segments[1:]
            if rest == ["whoami-v2"] and method == "GET":
                return self._whoami(request)
            if rest == ["validate-yaml"] and method == "POST":
                return self._validate_yaml(request)
            if rest == ["repos", "create"] and method == "POST":
                return self._create_repo(request)
            if rest == ["repos", "delete"] and method == "DELETE":
                return self._delete_repo(request)
            if len(rest) >= 3 and rest[0] in _PLURAL_TO_TYPE:
                return self._route_repo_api(request, _PLURAL_TO_TYPE[rest[0]], f"{rest[1]}/{rest[2]}", rest[3:])
        elif segments[:2] == ["_localhub", "lfs"] and len(segments) == 4:
            if segments[2] == "upload" and method == "PUT":
                return self._lfs_upload(request, segments[3])
            if segments[2] == "verify" and method == "POST":
                return self._lfs_verify(request, segments[3])
        else:
            repo_type, rest = "model", segments
            if segments[:1] in (["datasets"], ["spaces"]):
                repo_type, rest = _PLURAL_TO_TYPE[segments[0]], segments[1:]
            if len(rest) == 6 and rest[1].endswith(".git") and rest[2:] == ["info", "lfs", "objects", "batch"]:
                if method == "POST":
                    return self._lfs_batch(request, repo_type, f"{rest[0]}/{rest[1][: -len('.git')]}")
            if len(rest) >= 5 and rest[2] == "resolve" and method in ("GET", "HEAD"):
                return self._resolve_file(request, repo_type, f"{rest[0]}/{rest[1]}", rest[3], "/".join(rest[4:]))
        raise HubError(404, f"LocalHub has no route for {method} {request.raw_path}")

    def _route_repo_api(self, request: _Request, repo_type: str, repo_id: str, tail: list[str]) -> _Response:
        method = request.method
        action = tail[0] if tail else None
        if not tail and method == "GET":
            return self._repo_info(request, repo_type, repo_id, None)
        if action == "revision" and len(tail) == 2 and method == "GET":
            return self._repo_info(request, repo_type, repo_id, tail[1])
        if action == "refs" and len(tail) == 1 and method == "GET":
            return self._refs(request, repo_type, repo_id)
        if action == "tree" and len(tail) >= 2 and method == "GET":
            return self._tree(request, repo_type, repo_id, tail[1], "/".join(tail[2:]))
        if action == "paths-info" and len(tail) == 2 and method == "POST":
            return self._paths_info(request, repo_type, repo_id, tail[1])
        if action == "commits" and len(tail) == 2 and method == "GET":
            return self._commits(request, repo_type, repo_id, tail[1])
        if action == "preupload" and len(tail) == 2 and method == "POST":
            return self._preupload(request, repo_type, repo_id, tail[1])
        if action == "commit" and len(tail) == 2 and method == "POST":
            return self._create_commit(request, repo_type, repo_id, tail[1])
        if action == "branch" and len(tail) == 2 and method in ("POST", "DELETE"):
            return self._branch(request, repo_type, repo_id, tail[1])
        if action == "tag" and len(tail) == 2 and method in ("POST", "DELETE"):
            return self._tag(request, repo_type, repo_id, tail[1])
        if action == "settings" and len(tail) == 1 and method == "PUT":
            return self._settings(request, repo_type, repo_id)
        if action in ("xet-write-token", "xet-read-token"):
            raise HubError(
                501,
                "LocalHub does not implement Xet storage. Disable it client side with HF_HUB_DISABLE_XET=1 "
                "(point_huggingface_hub_at() sets huggingface_hub.constants.HF_HUB_DISABLE_XET = True).",
            )
        raise HubError(404, f"LocalHub has no route for {method} {request.raw_path}")

    # -- account and validation endpoints ----------------------------------------------------

    def _whoami(self, request: _Request) -> _Response:
        self._check_fault("whoami")
        if request.token is None:
            raise HubError(401, "Invalid username or password.")
        return _json_response(
            {
                "type": "user",
                "id": hashlib.sha1(self.username.encode()).hexdigest()[:24],
                "name": self.username,
                "fullname": "LocalHub test user",
                "email": None,
                "emailVerified": False,
                "isPro": False,
                "canPay": False,
                "orgs": [],
                "auth": {
                    "type": "access_token",
                    "accessToken": {"displayName": "localhub", "role": "write", "createdAt": _now_iso()},
                },
            }
        )

    def _validate_yaml(self, request: _Request) -> _Response:
        self._check_fault("validate_yaml")
        request.json()  # must be JSON; the metadata itself is accepted as is
        return _json_response({"errors": [], "warnings": []})

    # -- repositories ------------------------------------------------------------------------

    def _create_repo(self, request: _Request) -> _Response:
        body = request.json()
        self._check_fault("create_repo")
        repo_type = body.get("type") or "model"
        if repo_type not in REPO_TYPES:
            raise HubError(400, f"Invalid repo type: {repo_type!r}")
        name = body.get("name")
        namespace = body.get("organization") or self.username
        if not isinstance(name, str) or not _NAME_RE.match(name) or not _NAME_RE.match(str(namespace)):
            raise HubError(400, f"Invalid repo name: {namespace}/{name}")
        if name.endswith(".git") or "--" in name or ".." in name:
            raise HubError(400, f"Invalid repo name: {namespace}/{name}")
        repo_id = f"{namespace}/{name}"
        visibility = body.get("visibility")
        private = visibility == "private" if visibility is not None else bool(body.get("private", False))
        url = self.repo_url(repo_id, repo_type)
        with self._lock:
            if (self._repo_dir(repo_type, repo_id) / "repo.json").is_file():
                raise HubError(409, f"You already created this {repo_type} repo", extra={"url": url})
            now = _now_iso()
            meta = {
                "id": repo_id,
                "type": repo_type,
                "private": private,
                "gated": False,
                "createdAt": now,
                "branches": {},
                "tags": {},
            }
            files = {".gitattributes": self._regular_entry(_INITIAL_GITATTRIBUTES.encode())}
            initial = self._write_commit(meta, None, files, "initial commit", "", "system")
            meta["branches"][DEFAULT_BRANCH] = initial["id"]
            self._save_meta(meta)
        return _json_response({"url": url, "name": repo_id, "id": uuid.uuid4().hex[:24]})

    def _delete_repo(self, request: _Request) -> _Response:
        body = request.json()
        self._check_fault("delete_repo")
        repo_type = body.get("type") or "model"
        repo_id = f"{body.get('organization') or self.username}/{body.get('name')}"
        with self._lock:
            self._load_meta(repo_type, repo_id)
            shutil.rmtree(self._repo_dir(repo_type, repo_id))
            for key in [key for key in self._commit_cache if key[:2] == (repo_type, repo_id)]:
                del self._commit_cache[key]
        return _json_response({})

    def _settings(self, request: _Request, repo_type: str, repo_id: str) -> _Response:
        body = request.json()
        self._check_fault("settings")
        with self._lock:
            meta = self._readable_repo(request, repo_type, repo_id)
            if "visibility" in body:
                meta["private"] = body["visibility"] == "private"
            elif "private" in body:
                meta["private"] = bool(body["private"])
            if "gated" in body:
                meta["gated"] = body["gated"]
            self._save_meta(meta)
        return _json_response({})

    def _repo_info(self, request: _Request, repo_type: str, repo_id: str, revision: str | None) -> _Response:
        self._check_fault("repo_info")
        meta = self._readable_repo(request, repo_type, repo_id)
        sha = self._resolve(meta, revision if revision is not None else DEFAULT_BRANCH)
        commit = self._commit(repo_type, repo_id, sha)
        with_blobs = request.flag("blobs")
        siblings = []
        for path, entry in sorted(commit["files"].items()):
            sibling: dict[str, Any] = {"rfilename": path}
            if with_blobs:
                sibling.update({"size": entry["size"], "blobId": entry["oid"]})
                if entry["lfs"]:
                    sibling["lfs"] = {
                        "size": entry["size"],
                        "sha256": entry["sha256"],
                        "pointerSize": entry["pointerSize"],
                    }
            siblings.append(sibling)
        info: dict[str, Any] = {
            "_id": hashlib.sha1(f"{repo_type}/{repo_id}".encode()).hexdigest()[:24],
            "id": repo_id,
            "author": repo_id.split("/")[0],
            "sha": sha,
            "private": meta["private"],
            "gated": meta["gated"],
            "disabled": False,
            "createdAt": meta["createdAt"],
            "lastModified": commit["date"],
            "downloads": 0,
            "likes": 0,
            "tags": [],
            "siblings": siblings,
            "usedStorage": sum(entry["size"] for entry in commit["files"].values()),
        }
        if repo_type == "model":
            info["modelId"] = repo_id
        expand = request.query.get("expand") or request.query.get("expand[]")
        if expand:  # the Hub then returns only the requested properties
            info = {key: value for key, value in info.items() if key in {"_id", "id", *expand}}
        return _json_response(info)

    def _refs(self, request: _Request, repo_type: str, repo_id: str) -> _Response:
        self._check_fault("refs")
        meta = self._readable_repo(request, repo_type, repo_id)
        data: dict[str, Any] = {
            "branches": [
                {"name": name, "ref": f"refs/heads/{name}", "targetCommit": sha}
                for name, sha in sorted(meta["branches"].items())
            ],
            "tags": [
                {"name": name, "ref": f"refs/tags/{name}", "targetCommit": tag["commit"]}
                for name, tag in sorted(meta["tags"].items())
            ],
            "converts": [],
        }
        if request.flag("include_prs"):
            data["pullRequests"] = []
        return _json_response(data)

    # -- listings ----------------------------------------------------------------------------

    @staticmethod
    def _file_json(path: str, entry: dict[str, Any]) -> dict[str, Any]:
        data: dict[str, Any] = {"type": "file", "oid": entry["oid"], "size": entry["size"], "path": path}
        if entry["lfs"]:
            data["lfs"] = {"oid": entry["sha256"], "size": entry["size"], "pointerSize": entry["pointerSize"]}
        return data

    @staticmethod
    def _folder_oid(files: dict[str, dict[str, Any]], folder: str) -> str:
        prefix = folder + "/"
        listing = "\n".join(
            f"{path}:{entry['oid']}" for path, entry in sorted(files.items()) if path.startswith(prefix)
        )
        return hashlib.sha1(f"tree {folder}\n{listing}".encode()).hexdigest()

    @staticmethod
    def _folders(files: dict[str, dict[str, Any]]) -> set[str]:
        folders = set()
        for path in files:
            parts = path.split("/")
            for depth in range(1, len(parts)):
                folders.add("/".join(parts[:depth]))
        return folders

    def _last_commits(self, repo_type: str, repo_id: str, head: str, paths: set[str]) -> dict[str, dict[str, Any]]:
        """For each path, the newest commit (from `head` back) that changed it."""

        def signature(files: dict[str, dict[str, Any]], path: str) -> Any:
            if path in files:
                return files[path]["oid"]
            prefix = path + "/"
            return tuple(sorted((p, e["oid"]) for p, e in files.items() if p.startswith(prefix)))

        found: dict[str, dict[str, Any]] = {}
        remaining = set(paths)
        sha: str | None = head
        while remaining and sha is not None:
            commit = self._commit(repo_type, repo_id, sha)
            parent_files = self._commit(repo_type, repo_id, commit["parent"])["files"] if commit["parent"] else {}
            for path in list(remaining):
                if signature(commit["files"], path) != signature(parent_files, path):
                    found[path] = {"id": commit["id"], "title": commit["message"], "date": commit["date"]}
                    remaining.discard(path)
            sha = commit["parent"]
        return found

    def _entries(self, repo_type: str, repo_id: str, sha: str, paths: list[str], expand: bool) -> list[dict[str, Any]]:
        files = self._commit(repo_type, repo_id, sha)["files"]
        folders = self._folders(files)
        entries = []
        for path in paths:
            if path in files:
                entries.append(self._file_json(path, files[path]))
            elif path in folders:
                entries.append({"type": "directory", "oid": self._folder_oid(files, path), "path": path})
        if expand and entries:
            last = self._last_commits(repo_type, repo_id, sha, {entry["path"] for entry in entries})
            for entry in entries:
                if entry["path"] in last:
                    entry["lastCommit"] = last[entry["path"]]
        return entries

    def _paginate(self, request: _Request, items: list[Any], render: Any = None) -> _Response:
        """One page of `items` with a GitHub-style ``Link: <...>; rel="next"`` header."""
        try:
            cursor = max(int(request.param("cursor") or 0), 0)
            limit = max(int(request.param("limit") or self.tree_page_size), 1)
        except ValueError:
            raise HubError(400, "Invalid cursor or limit") from None
        page = items[cursor : cursor + limit]
        headers = {}
        if cursor + limit < len(items):
            query = {name: values[0] for name, values in request.query.items()}
            query["cursor"] = str(cursor + limit)
            headers["Link"] = f'<{self.endpoint}{request.raw_path}?{urlencode(query)}>; rel="next"'
        return _json_response(render(page) if render else page, headers=headers)

    def _tree(self, request: _Request, repo_type: str, repo_id: str, revision: str, path: str) -> _Response:
        self._check_fault("tree")
        meta = self._readable_repo(request, repo_type, repo_id)
        sha = self._resolve(meta, revision)
        files = self._commit(repo_type, repo_id, sha)["files"]
        path = path.strip("/")
        folders = self._folders(files)
        if path and path not in folders:
            raise _entry_not_found(path, sha, f"'{path}' is not a folder of revision '{revision}'")
        prefix = f"{path}/" if path else ""
        if request.flag("recursive"):
            paths = sorted([p for p in files if p.startswith(prefix)] + [f for f in folders if f.startswith(prefix)])
        else:
            children = {prefix + p[len(prefix) :].split("/", 1)[0] for p in files if p.startswith(prefix)}
            paths = sorted(children)
        expand = request.flag("expand")
        return self._paginate(request, paths, lambda page: self._entries(repo_type, repo_id, sha, page, expand))

    def _paths_info(self, request: _Request, repo_type: str, repo_id: str, revision: str) -> _Response:
        content_type = (request.headers.get("Content-Type") or "").lower()
        if "json" in content_type:
            body = request.json()
            paths, expand = body.get("paths") or [], bool(body.get("expand"))
        else:  # the client sends a form: paths=a&paths=b&expand=False
            form = parse_qs(request.body().decode("utf-8"), keep_blank_values=True)
            paths, expand = form.get("paths", []), _is_truthy((form.get("expand") or ["false"])[0])
        self._check_fault("paths_info")
        if isinstance(paths, str):
            paths = [paths]
        meta = self._readable_repo(request, repo_type, repo_id)
        sha = self._resolve(meta, revision)
        wanted = list(dict.fromkeys(str(path).strip("/") for path in paths))
        return _json_response(self._entries(repo_type, repo_id, sha, wanted, expand))  # missing paths are omitted

    def _commits(self, request: _Request, repo_type: str, repo_id: str, revision: str) -> _Response:
        self._check_fault("commits")
        meta = self._readable_repo(request, repo_type, repo_id)
        sha: str | None = self._resolve(meta, revision)
        items = []
        while sha is not None:
            commit = self._commit(repo_type, repo_id, sha)
            item = {
                "id": commit["id"],
                "title": commit["message"],
                "message": commit["description"],
                "authors": [{"user": commit["author"]}],
                "date": commit["date"],
            }
            if "formatted" in request.query.get("expand[]", []):
                item["formatted"] = {"title": commit["message"], "message": commit["description"]}
            items.append(item)
            sha = commit["parent"]
        return self._paginate(request, items)

    # -- uploads -----------------------------------------------------------------------------

    def _upload_mode(self, path: str, size: int, sample: bytes) -> str:
        if size >= self.lfs_threshold:
            return "lfs"
        if os.path.splitext(path)[1].lower() in self.lfs_extensions:
            return "lfs"
        if self.lfs_binary_files and b"\0" in sample:
            return "lfs"
        return "regular"

    def _writable_branch(self, request: _Request, repo_type: str, repo_id: str, revision: str) -> tuple[dict, str]:
        if request.flag("create_pr"):
            raise HubError(400, "LocalHub does not support pull requests (create_pr=True)")
        meta = self._readable_repo(request, repo_type, repo_id)
        return meta, self._branch_for_write(meta, revision)

    def _preupload(self, request: _Request, repo_type: str, repo_id: str, revision: str) -> _Response:
        body = request.json()
        self._check_fault("preupload")
        meta, branch = self._writable_branch(request, repo_type, repo_id, revision)
        head = meta["branches"][branch]
        current = self._commit(repo_type, repo_id, head)["files"]
        answers = []
        for item in body.get("files") or []:
            path = _validate_repo_path(item.get("path"))
            try:
                sample = base64.b64decode(item.get("sample") or "")
                size = int(item.get("size", len(sample)))
            except (ValueError, TypeError):
                raise HubError(400, f"Invalid preupload entry for {path!r}") from None
            answer: dict[str, Any] = {
                "path": path,
                "uploadMode": self._upload_mode(path, size, sample),
                "shouldIgnore": False,
            }
            existing = current.get(path)
            if existing is not None:  # lets the client skip unchanged files
                answer["oid"] = existing["sha256"] if existing["lfs"] else existing["oid"]
            answers.append(answer)
        return _json_response({"files": answers, "commitOid": head})

    def _lfs_batch(self, request: _Request, repo_type: str, repo_id: str) -> _Response:
        body = request.json()
        self._check_fault("lfs_batch")
        self._readable_repo(request, repo_type, repo_id)
        if body.get("operation") != "upload":
            raise HubError(422, "LocalHub's LFS batch API supports only the 'upload' operation")
        objects = []
        for item in body.get("objects") or []:
            oid, size = item.get("oid"), item.get("size")
            if not isinstance(oid, str) or not _SHA256_RE.match(oid) or not isinstance(size, int) or size < 0:
                objects.append(
                    {"oid": str(oid), "size": size if isinstance(size, int) else 0,
                     "error": {"code": 422, "message": "Invalid oid or size"}}
                )  # fmt: skip
                continue
            if self._blob_size(oid) == size:
                objects.append({"oid": oid, "size": size})  # already stored: no actions, no upload
                continue
            upload_id = secrets.token_urlsafe(18)
            with self._lock:
                self._pending_lfs[upload_id] = (oid, size)
            objects.append(
                {
                    "oid": oid,
                    "size": size,
                    "authenticated": True,
                    "actions": {
                        # No "chunk_size" header: the client then uploads with one plain PUT.
                        "upload": {"href": f"{self.endpoint}/_localhub/lfs/upload/{upload_id}", "header": {}},
                        "verify": {"href": f"{self.endpoint}/_localhub/lfs/verify/{upload_id}", "header": {}},
                    },
                }
            )
        return _json_response(
            {"transfer": "basic", "objects": objects, "hash_algo": "sha256"},
            headers={"Content-Type": "application/vnd.git-lfs+json"},
        )

    def _lfs_upload(self, request: _Request, upload_id: str) -> _Response:
        self._check_fault("lfs_upload")
        with self._lock:
            pending = self._pending_lfs.get(upload_id)
        if pending is None:
            raise HubError(404, "Unknown or expired LFS upload URL")
        oid, size = pending
        digest, received = hashlib.sha256(), 0
        fd, tmp_name = tempfile.mkstemp(dir=self.root / "tmp", prefix=f"{oid}.")
        tmp = Path(tmp_name)
        try:
            with os.fdopen(fd, "wb") as out:
                for chunk in request.iter_body():
                    digest.update(chunk)
                    received += len(chunk)
                    out.write(chunk)
            if received != size:
                raise HubError(400, f"LFS object size mismatch: expected {size} bytes, received {received}")
            if digest.hexdigest() != oid:
                raise HubError(400, f"LFS object sha256 mismatch: expected {oid}, received {digest.hexdigest()}")
            target = self._blob_path(oid)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)
        with self._lock:
            self._lfs_uploads.append(oid)
        return _Response(status=200)

    def _lfs_verify(self, request: _Request, upload_id: str) -> _Response:
        body = request.json()
        self._check_fault("lfs_verify")
        with self._lock:
            pending = self._pending_lfs.get(upload_id)
        if pending is None:
            raise HubError(404, "Unknown or expired LFS verify URL")
        oid, size = pending
        if body.get("oid") != oid or body.get("size") != size:
            raise HubError(422, "LFS verify request does not match the uploaded object")
        if self._blob_size(oid) != size:
            raise HubError(404, f"LFS object {oid} was not uploaded")
        with self._lock:
            self._pending_lfs.pop(upload_id, None)
        return _json_response({"message": "Object verified"})

    def _create_commit(self, request: _Request, repo_type: str, repo_id: str, revision: str) -> _Response:
        raw = request.body()
        self._check_fault("commit")
        try:
            lines = [json.loads(line) for line in raw.decode("utf-8").splitlines() if line.strip()]
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise HubError(400, f"Commit payload is not valid NDJSON: {exc}") from None
        if not lines or lines[0].get("key") != "header":
            raise HubError(400, "Commit payload must start with a 'header' line")
        header = lines[0].get("value") or {}
        summary = str(header.get("summary") or "").strip()
        if not summary:
            raise HubError(400, "Commit summary (message) must not be empty")
        with self._lock:
            meta, branch = self._writable_branch(request, repo_type, repo_id, revision)
            head = meta["branches"][branch]
            parent_commit = header.get("parentCommit")
            if parent_commit is not None and parent_commit != head:
                raise HubError(412, "A commit has happened since. Please refresh and try again.")
            files = dict(self._commit(repo_type, repo_id, head)["files"])
            for line in lines[1:]:
                self._apply_operation(files, line.get("key"), line.get("value") or {}, head)
            author = self.username if request.token is not None else "anonymous"
            commit = self._write_commit(meta, head, files, summary, str(header.get("description") or ""), author)
            meta["branches"][branch] = commit["id"]
            self._save_meta(meta)
        return _json_response(
            {
                "success": True,
                "commitOid": commit["id"],
                "commitUrl": f"{self.repo_url(repo_id, repo_type)}/commit/{commit['id']}",
                "hookOutput": "",
                "pullRequestUrl": None,
            }
        )

    def _apply_operation(self, files: dict[str, dict[str, Any]], key: Any, value: dict[str, Any], head: str) -> None:
        if key == "file":
            path = _validate_repo_path(value.get("path"))
            content = value.get("content") or ""
            if value.get("encoding", "base64") == "base64":
                try:
                    data = base64.b64decode(content, validate=True)
                except ValueError:
                    raise HubError(400, f"Invalid base64 content for {path!r}") from None
            else:
                data = str(content).encode("utf-8")
            files[path] = self._regular_entry(data)
        elif key == "lfsFile":
            path = _validate_repo_path(value.get("path"))
            oid = value.get("oid")
            if value.get("algo", "sha256") != "sha256" or not isinstance(oid, str) or not _SHA256_RE.match(oid):
                raise HubError(400, f"Invalid LFS pointer for {path!r}")
            stored = self._blob_size(oid)
            if stored is None:
                raise HubError(422, f"LFS object {oid} for {path!r} was never uploaded")
            if value.get("size") is not None and value["size"] != stored:
                raise HubError(422, f"LFS object {oid} has {stored} bytes, commit says {value['size']}")
            files[path] = self._lfs_entry(oid, stored)
        elif key == "deletedFile":
            path = _validate_repo_path(value.get("path"))
            if files.pop(path, None) is None:
                raise _entry_not_found(path, head, f"A file with this name doesn't exist: '{path}'")
        elif key == "deletedFolder":
            folder = _validate_repo_path(str(value.get("path") or "").strip("/"))
            doomed = [path for path in files if path.startswith(folder + "/")]
            if not doomed:
                raise _entry_not_found(folder, head, f"A folder with this name doesn't exist: '{folder}'")
            for path in doomed:
                del files[path]
        else:
            raise HubError(400, f"Unknown commit operation {key!r}")

    # -- refs --------------------------------------------------------------------------------

    def _branch(self, request: _Request, repo_type: str, repo_id: str, branch: str) -> _Response:
        body = request.json() if request.method == "POST" else {}
        self._check_fault("branch")
        with self._lock:
            meta = self._readable_repo(request, repo_type, repo_id)
            if request.method == "DELETE":
                if branch not in meta["branches"]:
                    raise _revision_not_found(branch)
                if branch == DEFAULT_BRANCH:
                    raise HubError(403, f"Cannot delete the default branch '{DEFAULT_BRANCH}'")
                del meta["branches"][branch]
            else:
                if not _REF_NAME_RE.match(branch) or ".." in branch or branch.startswith("refs/"):
                    raise HubError(400, f"Invalid branch name: {branch!r}")
                if branch in meta["branches"]:
                    raise HubError(409, f"Reference already exists: refs/heads/{branch}")
                starting_point = body.get("startingPoint") or DEFAULT_BRANCH
                if not isinstance(starting_point, str):
                    raise HubError(400, f"Invalid startingPoint: {starting_point!r}")
                meta["branches"][branch] = self._resolve(meta, starting_point)
            self._save_meta(meta)
        return _json_response({})

    def _tag(self, request: _Request, repo_type: str, repo_id: str, name: str) -> _Response:
        body = request.json() if request.method == "POST" else {}
        self._check_fault("tag")
        with self._lock:
            meta = self._readable_repo(request, repo_type, repo_id)
            if request.method == "DELETE":  # the segment is the tag name
                if name not in meta["tags"]:
                    raise _revision_not_found(name)
                del meta["tags"][name]
            else:  # the segment is the revision to tag
                tag = body.get("tag")
                if not isinstance(tag, str) or not _REF_NAME_RE.match(tag) or ".." in tag or tag.startswith("refs/"):
                    raise HubError(400, f"Invalid tag name: {tag!r}")
                if tag in meta["tags"]:
                    raise HubError(409, f"Tag already exists: {tag}")
                meta["tags"][tag] = {"commit": self._resolve(meta, name), "message": body.get("message")}
            self._save_meta(meta)
        return _json_response({})

    # -- downloads ---------------------------------------------------------------------------

    def _resolve_file(self, request: _Request, repo_type: str, repo_id: str, revision: str, path: str) -> _Response:
        self._check_fault("resolve")
        meta = self._readable_repo(request, repo_type, repo_id)
        sha = self._resolve(meta, revision)
        entry = self._commit(repo_type, repo_id, sha)["files"].get(path)
        if entry is None:
            raise _entry_not_found(path, sha)
        size = entry["size"]
        basename = quote(path.rsplit("/", 1)[-1])
        headers = {
            "X-Repo-Commit": sha,
            "ETag": f'"{entry["oid"]}"',
            "Accept-Ranges": "bytes",
            "Content-Type": "application/octet-stream",
            "Content-Disposition": f"inline; filename*=UTF-8''{basename}; filename=\"{basename}\";",
        }
        if entry["lfs"]:
            headers["X-Linked-Etag"] = f'"{entry["sha256"]}"'
            headers["X-Linked-Size"] = str(size)
        start, length, status = 0, size, 200
        range_header = request.headers.get("Range")
        if range_header:
            match = _RANGE_RE.match(range_header)
            first, last = (match.group(1), match.group(2)) if match else ("", "")
            if first:
                start = int(first)
                end = min(int(last), size - 1) if last else size - 1
            elif last:  # suffix range: the last N bytes
                start, end = max(size - int(last), 0), size - 1
            else:
                start, end = 0, -1
            if not match or start >= size or end < start:
                raise HubError(
                    416, f"Range not satisfiable: {range_header}", headers={"Content-Range": f"bytes */{size}"}
                )
            length, status = end - start + 1, 206
            headers["Content-Range"] = f"bytes {start}-{end}/{size}"
        blob = self._blob_path(entry["sha256"])
        return _Response(status=status, headers=headers, file=blob, offset=start, length=length)


# ----------------------------------------------------------------------------------------------
# Pointing huggingface_hub (and lerobot) at a LocalHub
# ----------------------------------------------------------------------------------------------


_MISSING = object()
#: Hosts whose requests `point_huggingface_hub_at` sends to the local endpoint instead.
_HUB_HOSTS = frozenset({"huggingface.co", "www.huggingface.co", "hf.co", "hub-ci.huggingface.co"})


@dataclasses.dataclass(frozen=True)
class HubClientEnv:
    """What `point_huggingface_hub_at` set up."""

    endpoint: str
    hf_home: Path
    hub_cache: Path  #: huggingface_hub's cache (``HF_HUB_CACHE``)
    lerobot_home: Path  #: lerobot's dataset root (``HF_LEROBOT_HOME``); its Hub cache is ``/ "hub"``
    token: str | None


def _module_namespaces(exclude: Any = None) -> Iterator[tuple[Any, dict[str, Any]]]:
    """(module, vars(module)) for every loaded module except `exclude`."""
    for module in list(sys.modules.values()):
        if module is None or module is exclude:
            continue
        try:
            yield module, vars(module)
        except TypeError:
            continue


class _Patcher:
    """Records attribute and environment changes so they can be undone in reverse order.

    Modules imported while the patches are active may have copied a patched value
    (``from huggingface_hub.constants import ENDPOINT``); `undo` puts those copies back too.
    """

    def __init__(self) -> None:
        self._undo: list[tuple[Any, str, Any]] = []
        self._patched_values: list[tuple[str, Any, Any]] = []  # (name, old, new)
        self._modules_at_start = set(sys.modules)

    def setattr(self, target: Any, name: str, value: Any) -> None:
        self._undo.append((target, name, getattr(target, name, _MISSING)))
        setattr(target, name, value)

    def setattr_with_copies(self, module: Any, name: str, value: Any) -> None:
        """Set ``module.name`` and every ``from module import name`` copy in loaded modules.

        Copies are found by identity (the very same object bound under the same name), so
        unrelated attributes that merely compare equal are left alone.
        """
        old = getattr(module, name, _MISSING)
        if old is _MISSING:
            return
        self.setattr(module, name, value)
        if isinstance(old, (bool, int, float)) or old is None:
            return  # small immutables are shared by everyone; identity says nothing
        self._patched_values.append((name, old, value))
        for other, namespace in _module_namespaces(exclude=module):
            if namespace.get(name, _MISSING) is old:
                self.setattr(other, name, value)

    def setenv(self, name: str, value: str | None) -> None:
        self._undo.append((os.environ, name, os.environ.get(name, _MISSING)))
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value

    def modules_imported_since_start(self) -> set[str]:
        return set(sys.modules) - self._modules_at_start

    def undo(self) -> None:
        new_modules = self.modules_imported_since_start()
        for module, namespace in _module_namespaces():
            if getattr(module, "__name__", None) not in new_modules:
                continue
            for name, old, new in self._patched_values:
                if namespace.get(name, _MISSING) is new:
                    setattr(module, name, old)
        while self._undo:
            target, name, old = self._undo.pop()
            if target is os.environ:
                if old is _MISSING:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = old
            elif old is _MISSING:
                with contextlib.suppress(AttributeError):
                    delattr(target, name)
            else:
                setattr(target, name, old)


def _rebase_lerobot_paths() -> None:
    """Recompute lerobot's import-time cache paths from the current environment.

    Used when ``lerobot.utils.constants`` was first imported while `point_huggingface_hub_at`
    was active: its paths then point into the temporary HF_HOME. This mirrors the module's own
    formulas, so the result is what a fresh import would give now.
    """
    import huggingface_hub.constants as hf_constants

    module = sys.modules.get("lerobot.utils.constants")
    if module is None:
        return
    default_home = Path(hf_constants.HF_HOME) / "lerobot"
    home = Path(os.getenv("HF_LEROBOT_HOME", default_home)).expanduser()
    calibration = Path(os.getenv("HF_LEROBOT_CALIBRATION", home / "calibration")).expanduser()
    updates = {
        "default_cache_path": default_home,
        "HF_LEROBOT_HOME": home,
        "HF_LEROBOT_HUB_CACHE": home / "hub",
        "default_calibration_path": home / "calibration",
        "HF_LEROBOT_CALIBRATION": calibration,
    }
    permanent = _Patcher()  # never undone: this *is* the restoration
    for name, value in updates.items():
        permanent.setattr_with_copies(module, name, value)


def _make_client_factories(endpoint: str, isolate_network: bool) -> tuple[Any, Any]:
    """httpx client factories (sync, async) that send Hub-host requests to `endpoint`."""
    import httpx
    from huggingface_hub.utils import _http as hf_http

    target = httpx.URL(endpoint)

    def reroute(request: Any) -> None:
        host = (request.url.host or "").lower()
        if host in _HUB_HOSTS:
            request.url = request.url.copy_with(scheme=target.scheme, host=target.host, port=target.port)
            request.headers["Host"] = target.netloc.decode("ascii")
            return
        if not isolate_network:
            return
        try:
            loopback = host == "localhost" or ipaddress.ip_address(host.strip("[]")).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise httpx.ConnectError(f"LocalHub test guard: refusing to contact {request.url}", request=request)

    class RoutingTransport(httpx.HTTPTransport):
        def handle_request(self, request: Any) -> Any:
            reroute(request)
            return super().handle_request(request)

    class AsyncRoutingTransport(httpx.AsyncHTTPTransport):
        async def handle_async_request(self, request: Any) -> Any:
            reroute(request)
            return await super().handle_async_request(request)

    # Same settings as huggingface_hub's default factories, plus the routing transport.
    def client_factory() -> Any:
        return httpx.Client(
            event_hooks={"request": [hf_http.hf_request_event_hook]},
            follow_redirects=True,
            timeout=None,
            transport=RoutingTransport(),
        )

    def async_client_factory() -> Any:
        return httpx.AsyncClient(
            event_hooks={
                "request": [hf_http.async_hf_request_event_hook],
                "response": [hf_http.async_hf_response_event_hook],
            },
            follow_redirects=True,
            timeout=None,
            transport=AsyncRoutingTransport(),
        )

    return client_factory, async_client_factory


@contextlib.contextmanager
def point_huggingface_hub_at(
    endpoint: str,
    *,
    token: str | None = None,
    hf_home: str | os.PathLike[str] | None = None,
    lerobot_home: str | os.PathLike[str] | None = None,
    disable_xet: bool = True,
    isolate_network: bool = True,
) -> Iterator[HubClientEnv]:
    """Point the in-process ``huggingface_hub`` client (and lerobot) at `endpoint`; undo on exit.

    ``huggingface_hub`` reads its environment once, at import, into
    ``huggingface_hub.constants`` (and a few modules copy values with ``from ... import``), so
    setting ``HF_ENDPOINT`` alone does nothing in a process that already imported it. This
    context manager, for its duration:

    * sets the environment for subprocesses and later imports: ``HF_ENDPOINT``, ``HF_HOME``,
      ``HF_HUB_CACHE``, ``HF_ASSETS_CACHE``, ``HF_XET_CACHE``, ``HF_TOKEN_PATH``,
      ``HF_HUB_DISABLE_TELEMETRY=1``, ``HF_HUB_DISABLE_XET=1``, ``HF_LEROBOT_HOME``, ``HF_TOKEN``
      (= `token`, or removed); and removes ``HF_HUB_OFFLINE`` / ``HF_DATASETS_OFFLINE`` /
      ``TRANSFORMERS_OFFLINE`` / ``HUGGING_FACE_HUB_TOKEN``;
    * patches the matching ``huggingface_hub.constants`` (``ENDPOINT``,
      ``HUGGINGFACE_CO_URL_TEMPLATE``, caches, token paths, ``HF_HUB_OFFLINE=False``,
      ``HF_HUB_DISABLE_TELEMETRY``, ``HF_HUB_DISABLE_XET``, ``HF_URL_HOSTS``) and every copy
      of them in loaded modules; ``datasets.config``'s endpoint and offline flags if loaded; and
      lerobot's ``HF_LEROBOT_HOME`` / ``HF_LEROBOT_HUB_CACHE`` (and their copies) if loaded;
      a module first imported inside the context gets its copies restored on exit, and if that
      module is lerobot's, its cache paths are recomputed from the restored environment;
    * installs an httpx client factory (``huggingface_hub.set_client_factory``) whose transport
      sends requests for huggingface.co / hf.co to `endpoint` -- ``RepoCard.validate`` (called
      by lerobot's ``push_to_hub``) hard-codes ``https://huggingface.co`` -- and, with
      `isolate_network`, refuses every other non-loopback host with ``httpx.ConnectError``.

    Args:
        endpoint: The server's base URL, e.g. ``LocalHub.endpoint``.
        token: Token the client sends when none is passed explicitly (``HF_TOKEN``). Without it,
            calls are anonymous: the user's real token is hidden (token file moved into
            `hf_home`, token variables removed).
        hf_home: ``HF_HOME`` to use; a temporary directory (removed on exit) if omitted.
        lerobot_home: lerobot's dataset root; ``hf_home / "lerobot"`` if omitted.
        disable_xet: Keep True with LocalHub: with ``hf_xet`` installed the client uploads
            through Xet, which LocalHub does not implement.
        isolate_network: Refuse non-loopback hosts (other than the rerouted Hub hosts).

    Yields:
        A `HubClientEnv` with the endpoint and the directories in use.
    """
    import huggingface_hub
    import huggingface_hub.constants as hf_constants
    from huggingface_hub.utils import _http as hf_http

    endpoint = endpoint.rstrip("/")
    with contextlib.ExitStack() as stack:
        if hf_home is None:
            hf_home = stack.enter_context(tempfile.TemporaryDirectory(prefix="localhub-hf-home-"))
        home = Path(hf_home).resolve()
        home.mkdir(parents=True, exist_ok=True)
        lerobot_root = Path(lerobot_home).resolve() if lerobot_home is not None else home / "lerobot"
        paths = {
            "HF_HOME": home,
            "HF_HUB_CACHE": home / "hub",
            "HF_ASSETS_CACHE": home / "assets",
            "HF_XET_CACHE": home / "xet",
            "HF_TOKEN_PATH": home / "token",
        }

        patcher = _Patcher()
        lerobot_loaded_at_start = "lerobot.utils.constants" in sys.modules

        def restore() -> None:
            patcher.undo()
            if not lerobot_loaded_at_start and "lerobot.utils.constants" in sys.modules:
                _rebase_lerobot_paths()

        stack.callback(restore)

        # 1. Environment: subprocesses and modules imported later read it.
        patcher.setenv("HF_ENDPOINT", endpoint)
        for name, path in paths.items():
            patcher.setenv(name, str(path))
        patcher.setenv("HF_HUB_DISABLE_TELEMETRY", "1")
        patcher.setenv("HF_HUB_DISABLE_XET", "1" if disable_xet else None)
        patcher.setenv("HF_LEROBOT_HOME", str(lerobot_root))
        for name in ("HF_HUB_OFFLINE", "HF_DATASETS_OFFLINE", "TRANSFORMERS_OFFLINE", "HUGGING_FACE_HUB_TOKEN"):
            patcher.setenv(name, None)
        patcher.setenv("HF_TOKEN", token)

        # 2. huggingface_hub's import-time constants, and the modules that copied them.
        constants = {
            "ENDPOINT": endpoint,
            "HUGGINGFACE_CO_URL_TEMPLATE": endpoint + "/{repo_id}/resolve/{revision}/{filename}",
            **{name: str(path) for name, path in paths.items()},
            "HUGGINGFACE_HUB_CACHE": str(paths["HF_HUB_CACHE"]),
            "HUGGINGFACE_ASSETS_CACHE": str(paths["HF_ASSETS_CACHE"]),
            "HF_STORED_TOKENS_PATH": str(home / "stored_tokens"),
        }
        for name, value in constants.items():
            patcher.setattr_with_copies(hf_constants, name, value)
        patcher.setattr(hf_constants, "HF_HUB_OFFLINE", False)
        patcher.setattr(hf_constants, "HF_HUB_DISABLE_TELEMETRY", True)
        if disable_xet:
            patcher.setattr(hf_constants, "HF_HUB_DISABLE_XET", True)
        host = (urlsplit(endpoint).hostname or "").lower()
        patcher.setattr(hf_constants, "HF_URL_HOSTS", frozenset(hf_constants.HF_URL_HOSTS | {host}))

        # 3. Other libraries' copies, only if they are already imported (later imports read the env).
        datasets_config = sys.modules.get("datasets.config")
        if datasets_config is not None:
            patcher.setattr_with_copies(datasets_config, "HF_ENDPOINT", endpoint)
            patcher.setattr_with_copies(
                datasets_config, "HUB_DATASETS_URL", endpoint + "/datasets/{repo_id}/resolve/{revision}/{path}"
            )
            for name in ("HF_HUB_OFFLINE", "HF_DATASETS_OFFLINE"):
                if hasattr(datasets_config, name):
                    patcher.setattr(datasets_config, name, False)
        lerobot_constants = sys.modules.get("lerobot.utils.constants")
        if lerobot_constants is not None:
            patcher.setattr_with_copies(lerobot_constants, "HF_LEROBOT_HOME", lerobot_root)
            patcher.setattr_with_copies(lerobot_constants, "HF_LEROBOT_HUB_CACHE", lerobot_root / "hub")

        # 4. HTTP client: reroute hard-coded Hub URLs and guard against real network access.
        previous_factory = hf_http._GLOBAL_CLIENT_FACTORY
        previous_async_factory = hf_http._GLOBAL_ASYNC_CLIENT_FACTORY
        client_factory, async_client_factory = _make_client_factories(endpoint, isolate_network)
        huggingface_hub.set_client_factory(client_factory)  # also closes the current session
        huggingface_hub.set_async_client_factory(async_client_factory)
        stack.callback(huggingface_hub.set_async_client_factory, previous_async_factory)
        stack.callback(huggingface_hub.set_client_factory, previous_factory)

        yield HubClientEnv(
            endpoint=endpoint,
            hf_home=home,
            hub_cache=paths["HF_HUB_CACHE"],
            lerobot_home=lerobot_root,
            token=token,
        )


# ----------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """``python -m cgtl_lr.testing.hub_server --root DIR [--port N]``: serve until Ctrl-C."""
    parser = argparse.ArgumentParser(description="Serve a local Hugging Face Hub for tests (loopback only).")
    parser.add_argument("--root", required=True, type=Path, help="storage directory (created if missing)")
    parser.add_argument("--host", default="127.0.0.1", help="loopback address to bind (default: 127.0.0.1)")
    parser.add_argument("--port", type=int, default=0, help="port (default: 0, any free port)")
    parser.add_argument("--username", default="localhub-user", help="user name reported by whoami")
    parser.add_argument(
        "--lfs-threshold", type=int, default=DEFAULT_LFS_THRESHOLD, help="size in bytes from which files go LFS"
    )
    parser.add_argument("--require-token", action="store_true", help="answer 401 to requests without a token")
    parser.add_argument("--quiet", action="store_true", help="do not log requests")
    args = parser.parse_args(argv)
    hub = LocalHub(
        args.root,
        host=args.host,
        port=args.port,
        username=args.username,
        lfs_threshold=args.lfs_threshold,
        require_token=args.require_token,
        verbose=not args.quiet,
    )
    with hub:
        print(f"LocalHub serving {hub.root} at {hub.endpoint}", flush=True)
        print(f"  export HF_ENDPOINT={hub.endpoint} HF_HUB_DISABLE_XET=1", flush=True)
        try:
            threading.Event().wait()
        except KeyboardInterrupt:
            print("LocalHub stopping", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
