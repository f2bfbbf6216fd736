"""Fault injection for the test Hub: make chosen operations answer an HTTP error.

A fault is answered after the request body was read and before anything is stored. The
client retries 408/429/5xx with back-off (about 23 s before giving up) on preupload,
lfs_batch, lfs_upload and lfs_verify, but not on the commit call: so `fail_next_commit` uses
500 and `fail_uploads` 507, a status it never retries.
"""

from __future__ import annotations

import dataclasses
import threading

from .plumbing import ApiError

#: Operation names accepted by `Faults.inject`.
FAULT_OPERATIONS = frozenset({
    "whoami", "validate_yaml", "create_repo", "delete_repo", "settings", "repo_info", "refs",
    "tree", "paths_info", "commits", "preupload", "lfs_batch", "lfs_upload", "lfs_verify",
    "commit", "branch", "tag", "resolve",
})


@dataclasses.dataclass
class _Fault:
    status: int
    message: str
    remaining: int | None  # None: until cleared


class Faults:
    """The armed faults of one hub, by operation."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._armed: dict[str, _Fault] = {}

    def inject(self, operation: str, *, status: int = 500, message: str | None = None,
               count: int | None = 1) -> None:
        """Make the next `count` requests of `operation` fail (``count=None``: until cleared)."""
        if operation not in FAULT_OPERATIONS:
            raise ValueError(f"unknown operation {operation!r}; expected one of {sorted(FAULT_OPERATIONS)}")
        if count is not None and count < 1:
            raise ValueError(f"count must be >= 1 or None; got {count}")
        text = message or f"LocalHub: injected failure of '{operation}' (HTTP {status})"
        with self._lock:
            self._armed[operation] = _Fault(status, text, count)

    def clear(self, *operations: str) -> None:
        """Disarm the faults of `operations` (all of them when none is named)."""
        with self._lock:
            for operation in operations or list(self._armed):
                self._armed.pop(operation, None)

    def pending(self) -> dict[str, int | None]:
        """Operation -> remaining count (None: until cleared) of the faults still armed."""
        with self._lock:
            return {name: fault.remaining for name, fault in self._armed.items()}

    def check(self, operation: str) -> None:
        """Raise the fault armed for `operation`, if any, counting it down."""
        with self._lock:
            fault = self._armed.get(operation)
            if fault is None:
                return
            if fault.remaining is not None:
                fault.remaining -= 1
                if fault.remaining <= 0:
                    del self._armed[operation]
        raise ApiError(fault.status, fault.message)

    @property
    def fail_next_commit(self) -> bool:
        """True while a one-shot HTTP 500 on the next ``/commit`` call is armed; LFS objects
        uploaded before it stay in the blob store, but no branch moves."""
        return "commit" in self.pending()

    @fail_next_commit.setter
    def fail_next_commit(self, value: bool) -> None:
        if value:
            self.inject("commit", status=500, message="LocalHub: injected commit failure")
        else:
            self.clear("commit")

    @property
    def fail_uploads(self) -> bool:
        """While True, every LFS object upload and every commit fails with HTTP 507, so no push
        can change any repository."""
        return "lfs_upload" in self.pending()

    @fail_uploads.setter
    def fail_uploads(self, value: bool) -> None:
        if value:
            message = "LocalHub: injected upload failure (fail_uploads=True)"
            for operation in ("lfs_upload", "commit"):
                self.inject(operation, status=507, message=message, count=None)
        else:
            self.clear("lfs_upload", "commit")
