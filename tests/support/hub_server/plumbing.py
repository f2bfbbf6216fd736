"""HTTP plumbing of the test Hub: requests, responses, Hub-shaped errors and a server that stops.

The server serves each connection on a daemon thread it keeps track of; `HubHTTPServer.close`
shuts every open connection down (waking threads blocked on idle keep-alive sockets) and
joins them with a deadline, so stopping never waits on a client.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import socket
import socketserver
import sys
import threading
import time
from collections.abc import Callable, Iterator
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, unquote, urlsplit

CHUNK = 1024 * 1024
STOP_TIMEOUT_S = 5.0  # longest a stop waits for the connection threads


def is_truthy(value: str | None) -> bool:
    return value is not None and value.strip().lower() in {"1", "true", "yes", "on"}


def header_safe(text: str) -> str:
    """Collapse `text` to one printable ASCII line, fit for an HTTP header value."""
    return " ".join(text.encode("ascii", "replace").decode("ascii").split())[:1000]


@dataclasses.dataclass
class Response:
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


def json_response(data: Any, status: int = 200, headers: dict[str, str] | None = None) -> Response:
    return Response(status=status, body=json.dumps(data).encode("utf-8"),
                    headers={"Content-Type": "application/json; charset=utf-8", **(headers or {})})


class ApiError(Exception):
    """An error answered in the Hub's shape: JSON ``{"error": ...}`` plus ``X-Error-Code``, the
    header huggingface_hub maps to its exception classes (``RepoNotFound``,
    ``RevisionNotFound``, ``EntryNotFound``)."""

    def __init__(self, status: int, message: str, code: str | None = None,
                 headers: dict[str, str] | None = None, extra: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.status, self.message, self.code = status, message, code
        self.headers = dict(headers or {})
        self.extra = dict(extra or {})

    def to_response(self) -> Response:
        headers = {"X-Error-Message": header_safe(self.message), **self.headers}
        if self.code is not None:
            headers["X-Error-Code"] = self.code
        return json_response({"error": self.message, **self.extra}, status=self.status, headers=headers)


class Request:
    """A parsed request. The body is read lazily, so uploads can be streamed to disk."""

    def __init__(self, handler: Handler, method: str) -> None:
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
            raise ApiError(400, f"Request body is not valid JSON: {exc}") from None

    def drain(self) -> None:
        """Consume what is left of the body so the connection can serve the next request."""
        for _ in self._chunks:
            pass

    def param(self, name: str, default: str | None = None) -> str | None:
        values = self.query.get(name)
        return values[0] if values else default

    def flag(self, name: str) -> bool:
        return is_truthy(self.param(name))


class HubHTTPServer(HTTPServer):
    """Serves `app` (a callable from `Request` to `Response`), one daemon thread a connection."""

    allow_reuse_address = True

    def __init__(self, address: tuple[str, int], app: Callable[[Request], Response],
                 verbose: bool) -> None:
        self.app, self.verbose = app, verbose
        self.address_family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        self._connections: dict[socket.socket, threading.Thread] = {}
        self._connections_lock = threading.Lock()
        super().__init__(address, Handler)

    def server_bind(self) -> None:
        # HTTPServer.server_bind() looks the host name up in DNS for server_name; skip that.
        socketserver.TCPServer.server_bind(self)
        self.server_name, self.server_port = self.server_address[:2]

    def process_request(self, request: socket.socket, client_address: Any) -> None:
        thread = threading.Thread(target=self._serve_connection, args=(request, client_address),
                                  name=f"LocalHub-connection-{client_address[1]}", daemon=True)
        with self._connections_lock:
            self._connections[request] = thread
        thread.start()

    def _serve_connection(self, request: socket.socket, client_address: Any) -> None:
        try:
            self.finish_request(request, client_address)
        except Exception:
            self.handle_error(request, client_address)
        finally:
            with self._connections_lock:
                self._connections.pop(request, None)
            self.shutdown_request(request)

    def close(self, timeout: float = STOP_TIMEOUT_S) -> None:
        """Close the listening socket and every connection; join their threads until `timeout`."""
        self.server_close()
        with self._connections_lock:
            connections = list(self._connections.items())
        for connection, _ in connections:
            with contextlib.suppress(OSError):
                connection.shutdown(socket.SHUT_RDWR)
        deadline = time.monotonic() + timeout
        for _, thread in connections:
            thread.join(max(0.0, deadline - time.monotonic()))

    def handle_error(self, request: Any, client_address: Any) -> None:
        if self.verbose:
            super().handle_error(request, client_address)


class Handler(BaseHTTPRequestHandler):
    """Turns HTTP requests into calls of the server's app; no protocol logic lives here."""

    server: HubHTTPServer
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
                yield from self._read(size)
                self.rfile.readline(65537)  # CRLF after each chunk
        else:
            try:
                length = int(self.headers.get("Content-Length") or 0)
            except ValueError:
                length = 0
            yield from self._read(length)

    def _read(self, remaining: int) -> Iterator[bytes]:
        while remaining > 0:
            data = self.rfile.read(min(CHUNK, remaining))
            if not data:
                raise ConnectionError("client closed the connection mid-body")
            remaining -= len(data)
            yield data

    def _serve(self, method: str) -> None:
        try:
            if not self.path.startswith("/"):  # an absolute URL: the client takes us for a proxy
                refusal = f"LocalHub is not a proxy: refusing {method} {self.path}"
                response = ApiError(403, refusal).to_response()
                self.close_connection = True
            else:
                response = self.server.app(Request(self, method))
            self._write(response, head_only=method == "HEAD")
        except OSError:  # client went away (reset, broken pipe, timeout, stop)
            self.close_connection = True

    def _write(self, response: Response, head_only: bool) -> None:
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
                data = source.read(min(CHUNK, remaining))
                if not data:
                    break
                self.wfile.write(data)
                remaining -= len(data)

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (http.server signature)
        if self.server.verbose:
            sys.stderr.write(f"[LocalHub {self.address_string()}] {format % args}\n")
