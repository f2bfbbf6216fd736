"""A Hugging Face Hub protocol server on 127.0.0.1 for tests (test support, not the package).

`LocalHub` speaks the subset of the Hub's HTTP protocol that the real huggingface_hub client
(1.x) and lerobot use: create repositories, push commits (regular and Git-LFS files), manage
branches and tags, list trees and download files. Clients reach it only through the
environment they start with -- ``HF_ENDPOINT=hub.endpoint`` and ``HF_HUB_DISABLE_XET=1``
(with hf_xet installed, the client uploads through Xet, which this server does not speak) --
so tests run them in a subprocess (see `support.hub_client`)::

    with LocalHub(tmp_path / "hub") as hub:
        subprocess.run([...], env={..., "HF_ENDPOINT": hub.endpoint, "HF_HUB_DISABLE_XET": "1"})
        assert hub.store.list_files("user/ds")["data/file.parquet"].lfs

Modules, one job each: `plumbing` (HTTP), `storage` (blobs, commits, refs, LFS objects),
`api_repos` and `api_files` (the routes), `routes` (the URL map), `faults` (injected errors),
`server` (`LocalHub`), `cli` (``python -m support.hub_server``).

Protocol notes: every error is ``{"error": ...}`` plus the ``X-Error-Code`` header the client
maps to its exception classes (400 becomes BadRequestError, anything else HfHubHTTPError).
Downloads only use Xet when a response carries ``X-Xet-Hash`` or a tree entry ``xetHash``;
this server never sends them, and its ``xet-*-token`` routes answer 501.
"""

from .faults import FAULT_OPERATIONS
from .server import LocalHub, RequestRecord
from .storage import FileInfo

__all__ = ["FAULT_OPERATIONS", "FileInfo", "LocalHub", "RequestRecord"]
