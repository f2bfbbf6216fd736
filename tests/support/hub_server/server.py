"""`LocalHub`: a Hugging Face Hub protocol server on a loopback port, for tests.

It owns the storage (`store`), the fault switches (`faults`) and the record of requests; it
checks tokens, sends each request to its route and turns errors into Hub-shaped answers.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import os
import threading
import traceback
import uuid
from pathlib import Path
from typing import Any

from .faults import Faults
from .plumbing import ApiError, HubHTTPServer, Request, Response
from .routes import is_lfs_transfer, route
from .storage import URL_PREFIX, RepoStore


@dataclasses.dataclass(frozen=True)
class RequestRecord:
    """One request the hub answered (for assertions such as "the LFS batch API was used")."""

    method: str
    path: str  #: the URL path as sent by the client (still percent-encoded), without the query
    status: int
    token: str | None  #: the Bearer token of the ``Authorization`` header, if any


def loopback_address(host: str) -> str:
    """The address to bind for `host`, refusing anything that is not loopback."""
    if host == "localhost":
        return "127.0.0.1"
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        address = None
    if address is None or not address.is_loopback:
        raise ValueError(f"LocalHub binds only to loopback addresses; got {host!r}")
    return str(address)


class LocalHub:
    """A Hub-protocol server storing repositories under `root`; use it as a context manager.

    Args:
        root: Directory of blobs and repositories (created if missing; reused if it holds a
            previous hub's data).
        host: Loopback address to bind (``127.0.0.1``, ``::1`` or ``localhost``).
        port: TCP port; 0 picks a free one (see `endpoint` once started).
        require_token: Answer 401 to any request without a Bearer token.
        accepted_tokens: If given, tokens outside this set get 401 "Invalid credentials".
        verbose: Log every request and handler tracebacks to stderr.

    `tree_page_size` (an attribute) is the page size of the tree and commit listings, whose
    ``Link: rel="next"`` the client follows; tests lower it to see pagination.
    """

    username = "localhub-user"  #: whoami's answer, and the namespace of repos created without one

    def __init__(self, root: str | os.PathLike[str], host: str = "127.0.0.1", port: int = 0, *,
                 require_token: bool = False, accepted_tokens: set[str] | None = None,
                 verbose: bool = False) -> None:
        self._bind_host = loopback_address(host)
        self._requested_port = int(port)
        self.require_token = require_token
        self.accepted_tokens = frozenset(accepted_tokens) if accepted_tokens is not None else None
        self.tree_page_size = 1000
        self.verbose = verbose
        self.store = RepoStore(root)
        self.faults = Faults()
        self._records_lock = threading.Lock()
        self._requests: list[RequestRecord] = []
        self._tokens: list[str] = []
        self._httpd: HubHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self._endpoint: str | None = None

    @property
    def root(self) -> Path:
        return self.store.root

    # -- lifecycle -------------------------------------------------------------------------

    def start(self) -> LocalHub:
        """Bind the port and serve in a background thread. Returns self."""
        if self._httpd is not None:
            return self
        httpd = HubHTTPServer((self._bind_host, self._requested_port), self.handle, self.verbose)
        host = f"[{self._bind_host}]" if ":" in self._bind_host else self._bind_host
        self._endpoint = f"http://{host}:{httpd.server_address[1]}"
        self._httpd = httpd
        self._thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05},
                                        name=f"LocalHub-{httpd.server_address[1]}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close every connection; returns within a few seconds whatever the
        clients do (idempotent)."""
        httpd, thread = self._httpd, self._thread
        if httpd is None:
            return
        self._httpd = self._thread = None
        httpd.shutdown()  # ends serve_forever() within its poll interval
        httpd.close()
        if thread is not None:
            thread.join(timeout=5)

    def __enter__(self) -> LocalHub:
        return self.start()

    def __exit__(self, *exc_info: Any) -> None:
        self.stop()

    @property
    def is_running(self) -> bool:
        return self._httpd is not None

    @property
    def endpoint(self) -> str:
        """Base URL, e.g. ``http://127.0.0.1:54321``: the value for ``HF_ENDPOINT``."""
        if self._endpoint is None:
            raise RuntimeError("LocalHub is not started")
        return self._endpoint

    @property
    def port(self) -> int:
        return int(self.endpoint.rsplit(":", 1)[1])

    def repo_url(self, repo_id: str, repo_type: str = "dataset") -> str:
        """Web URL of a repo, as the Hub spells it (``{endpoint}/datasets/{repo_id}``)."""
        return f"{self.endpoint}/{URL_PREFIX[repo_type]}{repo_id}"

    # -- what clients sent -----------------------------------------------------------------

    @property
    def requests(self) -> list[RequestRecord]:
        """Every request answered so far, oldest first (a copy)."""
        with self._records_lock:
            return list(self._requests)

    @property
    def tokens_seen(self) -> list[str]:
        """Distinct Bearer tokens received, in order of first appearance."""
        with self._records_lock:
            return list(self._tokens)

    # -- request handling ------------------------------------------------------------------

    def handle(self, request: Request) -> Response:
        """Answer one request; the record exists once the client has its response."""
        try:
            if not is_lfs_transfer(request):
                self._check_token(request)
            response = route(self, request)
        except ApiError as exc:
            response = exc.to_response()
        except Exception as exc:  # a bug in this server: answer 500 rather than drop the connection
            if self.verbose:
                traceback.print_exc()
            response = ApiError(500, f"LocalHub internal error: {type(exc).__name__}: {exc}").to_response()
        request.drain()
        response.headers.setdefault("X-Request-Id", uuid.uuid4().hex)
        with self._records_lock:
            self._requests.append(RequestRecord(request.method, request.raw_path, response.status,
                                                request.token))
            if request.token is not None and request.token not in self._tokens:
                self._tokens.append(request.token)
        return response

    def _check_token(self, request: Request) -> None:
        if (request.token is not None and self.accepted_tokens is not None
                and request.token not in self.accepted_tokens):
            raise ApiError(401, "Invalid credentials in Authorization header")
        # Like the Hub, YAML validation is open to anonymous callers.
        if self.require_token and request.token is None and request.raw_path != "/api/validate-yaml":
            raise ApiError(401, "Authentication required: this LocalHub was started with require_token=True")
