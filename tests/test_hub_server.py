"""End-to-end tests of `cgtl_lr.testing.hub_server.LocalHub` driven by the real huggingface_hub client."""

from __future__ import annotations

import hashlib
import os
import signal
import socket
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest
from huggingface_hub import HfApi, constants, hf_hub_download, snapshot_download
from huggingface_hub.errors import (
    EntryNotFoundError,
    HfHubHTTPError,
    RepositoryNotFoundError,
    RevisionNotFoundError,
)
from huggingface_hub.utils import get_session

from cgtl_lr.testing.hub_server import FAULT_OPERATIONS, LocalHub, point_huggingface_hub_at

TOKEN = "hf_test"
REPO = "tester/demo"
REPO_ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------------------------
# Fixtures
# ---------------------------------------------------------------------------------------------


@pytest.fixture
def hub(tmp_path):
    with LocalHub(tmp_path / "hub-root") as server:
        yield server


@pytest.fixture
def client_env(hub, tmp_path, monkeypatch):
    """Real huggingface_hub client pointed at `hub`, with every cache under tmp_path."""
    hf_home = tmp_path / "hf-home"
    monkeypatch.setenv("HF_ENDPOINT", hub.endpoint)
    monkeypatch.setenv("HF_HUB_DISABLE_TELEMETRY", "1")
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.setenv("HF_HOME", str(hf_home))
    monkeypatch.setenv("HF_HUB_CACHE", str(hf_home / "hub"))
    with point_huggingface_hub_at(hub.endpoint, token=TOKEN, hf_home=hf_home) as env:
        yield env


@pytest.fixture
def api(hub, client_env):
    return HfApi(endpoint=hub.endpoint, token=TOKEN)


def _make_folder(root: Path) -> dict[str, bytes]:
    """A small LeRobot-shaped folder: text metadata, a parquet file and a >1 MB binary file."""
    files = {
        "meta/info.json": b'{"codebase_version": "v3.0", "fps": 10}\n',
        "meta/tasks.jsonl": b'{"task_index": 0, "task": "throw"}\n',
        "data/chunk-000/file-000.parquet": b"PAR1" + os.urandom(2048) + b"PAR1",
        "videos/observation.images.top/chunk-000/file-000.bin": os.urandom(1_500_000),
        "README.md": b"---\nlicense: apache-2.0\n---\n# demo\n",
    }
    for relpath, data in files.items():
        target = root / relpath
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    return files


def _local_files(root: Path) -> dict[str, bytes]:
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in root.rglob("*")
        if p.is_file() and ".cache" not in p.relative_to(root).parts
    }


def _push_folder(api: HfApi, tmp_path: Path, private: bool = False) -> tuple[dict[str, bytes], str]:
    api.create_repo(REPO, repo_type="dataset", private=private)
    files = _make_folder(tmp_path / "src")
    info = api.upload_folder(repo_id=REPO, repo_type="dataset", folder_path=tmp_path / "src")
    return files, info.oid


# ---------------------------------------------------------------------------------------------
# Accounts, repositories
# ---------------------------------------------------------------------------------------------


def test_whoami_accepts_any_token_and_records_it(hub, api):
    me = api.whoami()
    assert me["name"] == hub.username
    assert me["auth"]["accessToken"]["role"] == "write"
    assert hub.tokens_seen == [TOKEN]
    assert [(r.method, r.path, r.status, r.token) for r in hub.requests] == [("GET", "/api/whoami-v2", 200, TOKEN)]


def test_require_token_mode_answers_401_without_token(tmp_path):
    with LocalHub(tmp_path / "hub", require_token=True) as hub, point_huggingface_hub_at(hub.endpoint):
        HfApi(endpoint=hub.endpoint, token=TOKEN).create_repo(REPO, repo_type="dataset")
        anonymous = HfApi(endpoint=hub.endpoint, token=False)
        with pytest.raises(HfHubHTTPError) as excinfo:
            anonymous.list_repo_refs(REPO, repo_type="dataset")
        assert excinfo.value.response.status_code == 401
        assert "require_token" in str(excinfo.value)
        refs = HfApi(endpoint=hub.endpoint, token="another-token").list_repo_refs(REPO, repo_type="dataset")
        assert [b.name for b in refs.branches] == ["main"]
        assert hub.tokens_seen == [TOKEN, "another-token"]

    with LocalHub(tmp_path / "hub2", accepted_tokens={TOKEN}) as hub, point_huggingface_hub_at(hub.endpoint):
        HfApi(endpoint=hub.endpoint, token=TOKEN).create_repo(REPO, repo_type="dataset")
        with pytest.raises(HfHubHTTPError) as excinfo:
            HfApi(endpoint=hub.endpoint, token="wrong").list_repo_refs(REPO, repo_type="dataset")
        assert excinfo.value.response.status_code == 401
        assert not isinstance(excinfo.value, RepositoryNotFoundError)
        assert "Invalid credentials" in str(excinfo.value)


def test_create_repo_private_flag_and_exist_ok(hub, api):
    url = api.create_repo(REPO, repo_type="dataset", private=True)
    assert (url.repo_id, url.repo_type, str(url)) == (REPO, "dataset", f"{hub.endpoint}/datasets/{REPO}")
    assert api.dataset_info(REPO).private is True
    assert hub.repo_state(REPO)["private"] is True

    api.create_repo("tester/public", repo_type="dataset", private=False)
    assert api.dataset_info("tester/public").private is False

    with pytest.raises(HfHubHTTPError) as excinfo:
        api.create_repo(REPO, repo_type="dataset")
    assert excinfo.value.response.status_code == 409
    assert api.create_repo(REPO, repo_type="dataset", exist_ok=True).repo_id == REPO

    # A new repo starts, as on the Hub, with one commit holding .gitattributes.
    info = api.dataset_info(REPO, files_metadata=True)
    assert [s.rfilename for s in info.siblings] == [".gitattributes"]
    assert info.sha == hub.resolve_revision(REPO)

    # Private repos are invisible to anonymous callers; settings can flip visibility.
    with pytest.raises(RepositoryNotFoundError):
        HfApi(endpoint=hub.endpoint, token=False).dataset_info(REPO)
    api.update_repo_settings(REPO, repo_type="dataset", private=False)
    assert HfApi(endpoint=hub.endpoint, token=False).dataset_info(REPO).private is False

    # Models use the un-prefixed URL space; repo ids without namespace go to the user.
    model_url = api.create_repo("my-model")
    assert model_url.repo_id == f"{hub.username}/my-model" and model_url.repo_type == "model"
    assert api.model_info(f"{hub.username}/my-model").id == f"{hub.username}/my-model"
    api.upload_file(path_or_fileobj=b"{}", path_in_repo="config.json", repo_id=f"{hub.username}/my-model")
    assert Path(hf_hub_download(f"{hub.username}/my-model", "config.json", endpoint=hub.endpoint)).read_bytes() == b"{}"
    assert ("HEAD", f"/{hub.username}/my-model/resolve/main/config.json") in [(r.method, r.path) for r in hub.requests]

    api.delete_repo("tester/public", repo_type="dataset")
    assert not hub.repo_exists("tester/public")
    with pytest.raises(RepositoryNotFoundError):
        api.delete_repo("tester/public", repo_type="dataset")


# ---------------------------------------------------------------------------------------------
# Uploads and downloads
# ---------------------------------------------------------------------------------------------


def test_upload_folder_goes_through_lfs_and_snapshot_round_trips(hub, api, client_env, tmp_path):
    files, commit_oid = _push_folder(api, tmp_path, private=True)
    big_path = "videos/observation.images.top/chunk-000/file-000.bin"
    big_sha = hashlib.sha256(files[big_path]).hexdigest()

    stored = hub.list_files(REPO)
    assert commit_oid == hub.resolve_revision(REPO) == api.dataset_info(REPO).sha
    assert set(stored) == set(files) | {".gitattributes"}
    assert {path: info.lfs for path, info in stored.items() if path in files} == {
        "meta/info.json": False,
        "meta/tasks.jsonl": False,
        "README.md": False,
        "data/chunk-000/file-000.parquet": True,  # binary extension
        big_path: True,  # above the 1 MiB threshold
    }
    assert stored[big_path].sha256 == big_sha and stored[big_path].size == 1_500_000
    assert all(hub.read_file(REPO, path) == data for path, data in files.items())

    # The client used the classic LFS path (batch API + PUT + verify), not Xet.
    calls = [(r.method, r.path) for r in hub.requests]
    assert ("POST", f"/datasets/{REPO}.git/info/lfs/objects/batch") in calls
    assert sum(method == "PUT" for method, _ in calls) == 2
    assert not any("xet" in path for _, path in calls)
    parquet_sha = hashlib.sha256(files["data/chunk-000/file-000.parquet"]).hexdigest()
    assert sorted(hub.lfs_uploads) == sorted([big_sha, parquet_sha])

    # Server-side metadata as the client parses it.
    siblings = {s.rfilename: s for s in api.dataset_info(REPO, files_metadata=True).siblings}
    assert siblings[big_path].lfs.sha256 == big_sha and siblings[big_path].size == 1_500_000
    assert siblings["meta/info.json"].lfs is None and siblings["meta/info.json"].size == len(files["meta/info.json"])
    assert sorted(api.list_repo_files(REPO, repo_type="dataset")) == sorted(stored)
    assert api.file_exists(REPO, big_path, repo_type="dataset")
    assert not api.file_exists(REPO, "nope.txt", repo_type="dataset")

    # snapshot_download into a fresh local_dir returns identical bytes for every file.
    local = Path(
        snapshot_download(REPO, repo_type="dataset", local_dir=tmp_path / "dl", endpoint=hub.endpoint, token=TOKEN)
    )
    downloaded = _local_files(local)
    assert set(downloaded) == set(files) | {".gitattributes"}
    assert all(downloaded[path] == data for path, data in files.items())

    # Cache mode stays inside the patched HF_HUB_CACHE.
    snapshot = Path(snapshot_download(REPO, repo_type="dataset", endpoint=hub.endpoint, allow_patterns="meta/*"))
    assert snapshot.is_relative_to(client_env.hub_cache)
    assert snapshot.name == commit_oid
    assert (snapshot / "meta/info.json").read_bytes() == files["meta/info.json"]
    assert not (snapshot / big_path).exists()

    # Re-uploading unchanged content is detected through preupload oids: no new commit.
    again = api.upload_folder(repo_id=REPO, repo_type="dataset", folder_path=tmp_path / "src")
    assert again.oid == commit_oid


def test_tags_branches_and_revision_pinned_downloads(hub, api, tmp_path):
    files, first = _push_folder(api, tmp_path)
    api.create_tag(REPO, tag="v3.0", repo_type="dataset", tag_message="release")
    api.create_branch(REPO, branch="dev", repo_type="dataset")

    refs = api.list_repo_refs(REPO, repo_type="dataset")
    assert {(b.name, b.ref, b.target_commit) for b in refs.branches} == {
        ("main", "refs/heads/main", first),
        ("dev", "refs/heads/dev", first),
    }
    assert [(t.name, t.ref, t.target_commit) for t in refs.tags] == [("v3.0", "refs/tags/v3.0", first)]
    assert refs.converts == []

    # A later commit on main changes a file; the tag keeps the old content.
    second = api.upload_file(
        path_or_fileobj=b'{"codebase_version": "v3.0", "fps": 30}\n',
        path_in_repo="meta/info.json",
        repo_id=REPO,
        repo_type="dataset",
        commit_message="Change fps",
    ).oid
    assert second != first
    tagged = hf_hub_download(REPO, "meta/info.json", repo_type="dataset", revision="v3.0", endpoint=hub.endpoint)
    latest = hf_hub_download(REPO, "meta/info.json", repo_type="dataset", endpoint=hub.endpoint)
    assert Path(tagged).read_bytes() == files["meta/info.json"]
    assert Path(latest).read_bytes().endswith(b'"fps": 30}\n')
    by_sha = hf_hub_download(REPO, "meta/info.json", repo_type="dataset", revision=first, endpoint=hub.endpoint)
    assert Path(by_sha).read_bytes() == files["meta/info.json"]
    at_tag = Path(
        snapshot_download(REPO, repo_type="dataset", revision="v3.0", local_dir=tmp_path / "tag", endpoint=hub.endpoint)
    )
    assert (at_tag / "meta/info.json").read_bytes() == files["meta/info.json"]

    # Revisions resolve to commit ids.
    assert api.dataset_info(REPO, revision="v3.0").sha == first
    assert api.dataset_info(REPO, revision="dev").sha == first
    assert api.dataset_info(REPO, revision="refs/heads/main").sha == second
    assert api.resolve_revision(REPO, repo_type="dataset", revision="v3.0").resolved == first
    assert [c.commit_id for c in api.list_repo_commits(REPO, repo_type="dataset")][:2] == [second, first]

    # Branches move independently.
    dev_commit = api.upload_file(
        path_or_fileobj=b"dev only\n", path_in_repo="DEV.txt", repo_id=REPO, repo_type="dataset", revision="dev"
    ).oid
    assert hub.repo_state(REPO)["branches"] == {"main": second, "dev": dev_commit}
    assert "DEV.txt" not in hub.list_files(REPO) and "DEV.txt" in hub.list_files(REPO, "dev")

    # Conflicts and deletions behave as the client expects.
    with pytest.raises(HfHubHTTPError) as excinfo:
        api.create_tag(REPO, tag="v3.0", repo_type="dataset")
    assert excinfo.value.response.status_code == 409
    api.create_tag(REPO, tag="v3.0", repo_type="dataset", exist_ok=True)
    api.create_branch(REPO, branch="dev", repo_type="dataset", exist_ok=True)
    api.delete_tag(REPO, tag="v3.0", repo_type="dataset")
    with pytest.raises(RevisionNotFoundError):
        api.delete_tag(REPO, tag="v3.0", repo_type="dataset")
    api.delete_branch(REPO, branch="dev", repo_type="dataset")
    assert [b.name for b in api.list_repo_refs(REPO, repo_type="dataset").branches] == ["main"]


def test_missing_repo_revision_and_entry_raise_client_exceptions(hub, api, tmp_path):
    with pytest.raises(RepositoryNotFoundError):
        api.dataset_info("tester/missing")
    with pytest.raises(RepositoryNotFoundError):
        api.list_repo_refs("tester/missing", repo_type="dataset")
    with pytest.raises(RepositoryNotFoundError):
        hf_hub_download("tester/missing", "x.json", repo_type="dataset", endpoint=hub.endpoint)
    assert not api.repo_exists("tester/missing", repo_type="dataset")

    _push_folder(api, tmp_path)
    with pytest.raises(RevisionNotFoundError):
        api.dataset_info(REPO, revision="v9.9")
    with pytest.raises(RevisionNotFoundError):
        hf_hub_download(REPO, "meta/info.json", repo_type="dataset", revision="v9.9", endpoint=hub.endpoint)
    with pytest.raises(RevisionNotFoundError):  # sent URL-encoded as refs%2Fconvert%2Fparquet
        api.list_repo_files(REPO, repo_type="dataset", revision="refs/convert/parquet")
    with pytest.raises(RevisionNotFoundError):
        hf_hub_download(
            REPO, "meta/info.json", repo_type="dataset", revision="refs/convert/parquet", endpoint=hub.endpoint
        )
    assert f"/datasets/{REPO}/resolve/refs%2Fconvert%2Fparquet/meta/info.json" in [r.path for r in hub.requests]
    with pytest.raises(RevisionNotFoundError):
        snapshot_download(REPO, repo_type="dataset", revision="v9.9", local_dir=tmp_path / "x", endpoint=hub.endpoint)
    assert not api.revision_exists(REPO, "v9.9", repo_type="dataset")
    assert api.revision_exists(REPO, "main", repo_type="dataset")

    with pytest.raises(EntryNotFoundError):
        hf_hub_download(REPO, "meta/nope.json", repo_type="dataset", endpoint=hub.endpoint)
    with pytest.raises(EntryNotFoundError):
        list(api.list_repo_tree(REPO, "no/such/folder", repo_type="dataset"))
    with pytest.raises(EntryNotFoundError):
        api.delete_file("meta/nope.json", repo_id=REPO, repo_type="dataset")
    assert api.get_paths_info(REPO, ["meta/nope.json"], repo_type="dataset") == []


def test_tree_paths_info_and_pagination(hub, api, tmp_path):
    files, _ = _push_folder(api, tmp_path)
    hub.tree_page_size = 2
    hub.clear_requests()

    entries = list(api.list_repo_tree(REPO, repo_type="dataset", recursive=True))
    tree_calls = [r for r in hub.requests if "/tree/" in r.path]
    assert len(tree_calls) > 1  # the client followed Link: rel="next"
    file_paths = sorted(e.path for e in entries if hasattr(e, "size"))
    folder_paths = sorted(e.path for e in entries if hasattr(e, "tree_id"))
    assert file_paths == sorted(set(files) | {".gitattributes"})
    assert folder_paths == sorted(
        [
            "data",
            "data/chunk-000",
            "meta",
            "videos",
            "videos/observation.images.top",
            "videos/observation.images.top/chunk-000",
        ]
    )

    top = {e.path for e in api.list_repo_tree(REPO, repo_type="dataset")}
    assert top == {".gitattributes", "README.md", "data", "meta", "videos"}
    meta = {e.path for e in api.list_repo_tree(REPO, "meta", repo_type="dataset")}
    assert meta == {"meta/info.json", "meta/tasks.jsonl"}

    wanted = ["meta", "data/chunk-000/file-000.parquet", "missing"]
    infos = api.get_paths_info(REPO, wanted, repo_type="dataset", expand=True)
    by_path = {info.path: info for info in infos}
    assert set(by_path) == {"meta", "data/chunk-000/file-000.parquet"}
    parquet = by_path["data/chunk-000/file-000.parquet"]
    assert parquet.lfs.sha256 == hashlib.sha256(files["data/chunk-000/file-000.parquet"]).hexdigest()
    assert parquet.last_commit.oid == hub.resolve_revision(REPO)


def test_delete_patterns_and_folder_deletion(hub, api, tmp_path):
    files, _ = _push_folder(api, tmp_path)
    (tmp_path / "src" / "meta" / "tasks.jsonl").unlink()
    api.upload_folder(repo_id=REPO, repo_type="dataset", folder_path=tmp_path / "src", delete_patterns="meta/*")
    assert "meta/tasks.jsonl" not in hub.list_files(REPO) and "meta/info.json" in hub.list_files(REPO)
    api.delete_folder("videos", repo_id=REPO, repo_type="dataset")
    assert not any(path.startswith("videos/") for path in hub.list_files(REPO))
    assert ".gitattributes" in hub.list_files(REPO)


def test_download_headers_and_range_requests(hub, api, tmp_path):
    files, commit = _push_folder(api, tmp_path)
    big_path = "videos/observation.images.top/chunk-000/file-000.bin"
    url = f"{hub.endpoint}/datasets/{REPO}/resolve/main/{big_path}"
    with httpx.Client() as client:
        head = client.head(url)
        assert head.status_code == 200
        assert head.headers["X-Repo-Commit"] == commit
        assert head.headers["X-Linked-Etag"] == f'"{hashlib.sha256(files[big_path]).hexdigest()}"'
        assert head.headers["X-Linked-Size"] == head.headers["Content-Length"] == "1500000"
        part = client.get(url, headers={"Range": "bytes=10-19"})
        assert part.status_code == 206 and part.content == files[big_path][10:20]
        assert part.headers["Content-Range"] == "bytes 10-19/1500000"
        tail = client.get(url, headers={"Range": "bytes=-5"})
        assert tail.content == files[big_path][-5:]
        assert client.get(url, headers={"Range": "bytes=2000000-"}).status_code == 416
        regular = client.head(f"{hub.endpoint}/datasets/{REPO}/resolve/main/meta/info.json")
        assert regular.headers["ETag"].strip('"') == hub.list_files(REPO)["meta/info.json"].oid
        assert "X-Linked-Etag" not in regular.headers
        missing = client.get(f"{hub.endpoint}/datasets/{REPO}/resolve/main/nope")
        assert missing.status_code == 404 and missing.headers["X-Error-Code"] == "EntryNotFound"
        assert missing.json() == {"error": "Entry not found: 'nope'"}


# ---------------------------------------------------------------------------------------------
# Fault injection
# ---------------------------------------------------------------------------------------------


def test_fail_next_commit_raises_and_leaves_main_unchanged(hub, api, tmp_path):
    files, first = _push_folder(api, tmp_path)
    (tmp_path / "src" / "meta" / "info.json").write_bytes(b'{"changed": true}\n')
    (tmp_path / "src" / "extra.bin").write_bytes(os.urandom(1_200_000))

    hub.fail_next_commit = True
    assert hub.fail_next_commit
    with pytest.raises(HfHubHTTPError) as excinfo:
        api.upload_folder(repo_id=REPO, repo_type="dataset", folder_path=tmp_path / "src")
    assert excinfo.value.response.status_code == 500
    assert "injected commit failure" in str(excinfo.value)
    assert not hub.fail_next_commit  # one-shot
    assert hub.resolve_revision(REPO) == first
    assert hub.read_file(REPO, "meta/info.json") == files["meta/info.json"]
    assert "extra.bin" not in hub.list_files(REPO)

    retried = api.upload_folder(repo_id=REPO, repo_type="dataset", folder_path=tmp_path / "src")
    assert retried.oid != first and hub.read_file(REPO, "meta/info.json") == b'{"changed": true}\n'


def test_fail_uploads_blocks_lfs_and_commits(hub, api, tmp_path):
    _, first = _push_folder(api, tmp_path)
    (tmp_path / "src" / "new.bin").write_bytes(os.urandom(1_100_000))
    hub.fail_uploads = True
    with pytest.raises(Exception) as excinfo:
        api.upload_folder(repo_id=REPO, repo_type="dataset", folder_path=tmp_path / "src")
    cause = excinfo.value if isinstance(excinfo.value, HfHubHTTPError) else excinfo.value.__cause__
    assert isinstance(cause, HfHubHTTPError) and cause.response.status_code == 507
    assert "fail_uploads" in str(cause)
    with pytest.raises(HfHubHTTPError) as excinfo:  # regular files only: fails at the commit
        api.upload_file(path_or_fileobj=b"x\n", path_in_repo="x.txt", repo_id=REPO, repo_type="dataset")
    assert excinfo.value.response.status_code == 507
    assert hub.resolve_revision(REPO) == first
    hub.fail_uploads = False
    assert hub.pending_faults() == {}
    api.upload_folder(repo_id=REPO, repo_type="dataset", folder_path=tmp_path / "src")
    assert "new.bin" in hub.list_files(REPO)


def test_inject_fault_counts_and_validation(hub, api):
    api.create_repo(REPO, repo_type="dataset")
    hub.inject_fault("refs", status=503, message="refs are down", count=2)
    assert hub.pending_faults() == {"refs": 2}
    with httpx.Client() as client:
        statuses = [client.get(f"{hub.endpoint}/api/datasets/{REPO}/refs").status_code for _ in range(3)]
    assert statuses == [503, 503, 200]
    with pytest.raises(ValueError):
        hub.inject_fault("no-such-operation")
    assert "commit" in FAULT_OPERATIONS and "lfs_upload" in FAULT_OPERATIONS


# ---------------------------------------------------------------------------------------------
# Server behaviour: concurrency, shutdown, logging, loopback, CLI
# ---------------------------------------------------------------------------------------------


def test_concurrent_commits_and_downloads(hub, api, tmp_path):
    api.create_repo(REPO, repo_type="dataset")

    def commit(i: int) -> str:
        return api.upload_file(
            path_or_fileobj=f"file {i}\n".encode(), path_in_repo=f"f{i}.txt", repo_id=REPO, repo_type="dataset"
        ).oid

    with ThreadPoolExecutor(max_workers=8) as pool:
        oids = list(pool.map(commit, range(8)))
        assert len(set(oids)) == 8
        def download(i: int) -> str:
            return Path(hf_hub_download(REPO, f"f{i}.txt", repo_type="dataset", endpoint=hub.endpoint)).read_text()

        contents = list(pool.map(download, range(8)))
    assert contents == [f"file {i}\n" for i in range(8)]
    history = [c["id"] for c in hub.commit_history(REPO)]
    assert len(history) == 9 and set(oids) <= set(history)  # serialized: no commit lost


def test_stop_joins_all_threads_and_closes_port(tmp_path):
    before = set(threading.enumerate())
    hub = LocalHub(tmp_path / "hub").start()
    port = hub.port
    with httpx.Client() as client:  # keep-alive connections stay open while the hub stops
        for _ in range(3):
            assert client.get(f"{hub.endpoint}/api/datasets/a/b/refs").status_code == 404
        hub.stop()
    assert not hub.is_running
    assert set(threading.enumerate()) <= before
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1).close()
    hub.stop()  # idempotent


def test_quiet_by_default_and_verbose_on_request(tmp_path, capfd):
    with LocalHub(tmp_path / "quiet") as hub, httpx.Client() as client:
        client.get(f"{hub.endpoint}/api/whoami-v2")
        client.get(f"{hub.endpoint}/nothing/here")
    assert capfd.readouterr().err == ""
    with LocalHub(tmp_path / "loud", verbose=True) as hub, httpx.Client() as client:
        client.get(f"{hub.endpoint}/api/whoami-v2")
    assert "GET /api/whoami-v2" in capfd.readouterr().err


def test_binds_only_to_loopback(tmp_path):
    for host in ("0.0.0.0", "192.168.1.10", "example.com"):
        with pytest.raises(ValueError, match="loopback"):
            LocalHub(tmp_path / "hub", host=host)


def test_state_persists_across_restart(tmp_path):
    with LocalHub(tmp_path / "hub") as hub, point_huggingface_hub_at(hub.endpoint, token=TOKEN):
        api = HfApi(endpoint=hub.endpoint)
        api.create_repo(REPO, repo_type="dataset")
        oid = api.upload_file(path_or_fileobj=b"kept\n", path_in_repo="kept.txt", repo_id=REPO, repo_type="dataset").oid
    with LocalHub(tmp_path / "hub") as hub:
        assert hub.resolve_revision(REPO) == oid
        assert hub.read_file(REPO, "kept.txt") == b"kept\n"


def test_command_line_server(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen(
        [sys.executable, "-m", "cgtl_lr.testing.hub_server", "--root", str(tmp_path / "cli"), "--port", "0", "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("LocalHub serving"), line + proc.stderr.read()
        endpoint = line.rsplit(" at ", 1)[1].strip()
        assert endpoint.startswith("http://127.0.0.1:")
        response = httpx.get(f"{endpoint}/api/whoami-v2", headers={"Authorization": f"Bearer {TOKEN}"})
        assert response.json()["name"] == "localhub-user"
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "LocalHub stopping" in out


# ---------------------------------------------------------------------------------------------
# The patching helper
# ---------------------------------------------------------------------------------------------


def test_point_helper_patches_and_restores(tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    def snapshot():
        return (constants.ENDPOINT, constants.HF_HUB_CACHE, constants.HF_HUB_OFFLINE, constants.HF_HUB_DISABLE_XET)

    saved = snapshot()
    with LocalHub(tmp_path / "hub") as hub:
        with point_huggingface_hub_at(hub.endpoint, token=TOKEN, hf_home=tmp_path / "home") as env:
            assert constants.ENDPOINT == hub.endpoint == os.environ["HF_ENDPOINT"]
            assert constants.HUGGINGFACE_CO_URL_TEMPLATE.startswith(hub.endpoint + "/")
            assert constants.HF_HUB_CACHE == str(env.hub_cache) == str(tmp_path / "home" / "hub")
            assert constants.HF_HUB_DISABLE_XET is True and constants.HF_HUB_OFFLINE is False
            assert "HF_HUB_OFFLINE" not in os.environ and os.environ["HF_TOKEN"] == TOKEN

            # huggingface.co is rerouted to the local hub (RepoCard.validate hard-codes it) ...
            payload = {"content": "", "repoType": "dataset"}
            response = get_session().post("https://huggingface.co/api/validate-yaml", json=payload)
            assert response.status_code == 200 and hub.requests[-1].path == "/api/validate-yaml"
            # ... and any other non-loopback host is refused.
            with pytest.raises(httpx.ConnectError, match="LocalHub test guard"):
                get_session().get("https://example.com/")

            # HfApi() without explicit endpoint/token uses the patched constants and HF_TOKEN.
            HfApi().create_repo(REPO, repo_type="dataset")
            assert hub.requests[-1].token == TOKEN
        assert snapshot() == saved
        assert os.environ["HF_HUB_OFFLINE"] == "1" and os.environ.get("HF_ENDPOINT") != hub.endpoint


# ---------------------------------------------------------------------------------------------
# lerobot's own Hub usage
# ---------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_lerobot_get_safe_version_and_dataset_round_trip(hub, tmp_path, monkeypatch):
    np = pytest.importorskip("numpy")
    monkeypatch.setenv("HF_HUB_DISABLE_TELEMETRY", "1")
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    with point_huggingface_hub_at(hub.endpoint, token=TOKEN, hf_home=tmp_path / "hf-home") as env:
        # Imported inside the context on purpose: the helper must also undo what this import copies.
        lerobot_utils = pytest.importorskip("lerobot.datasets.utils")
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        # get_safe_version lists refs through HfApi() -- lerobot passes no endpoint and no token.
        api = HfApi(endpoint=hub.endpoint, token=TOKEN)
        api.create_repo("tester/versions", repo_type="dataset")
        api.create_tag("tester/versions", tag="v3.0", repo_type="dataset")
        assert lerobot_utils.get_safe_version("tester/versions", "v3.0") == "v3.0"
        assert lerobot_utils.get_safe_version("tester/versions", "v3.1") == "v3.0"  # latest compatible minor
        assert any(r.path == "/api/datasets/tester/versions/refs" and r.token == TOKEN for r in hub.requests)

        # Full LeRobotDataset v3.0 cycle: create locally, push_to_hub, pull back with and without root.
        features = {
            "observation.state": {"dtype": "float32", "shape": (3,), "names": None},
            "action": {"dtype": "float32", "shape": (2,), "names": None},
        }
        dataset = LeRobotDataset.create(
            "tester/lerobot", fps=10, features=features, root=tmp_path / "local", use_videos=False
        )
        for _episode in range(2):
            for i in range(4):
                obs = np.full(3, i, np.float32)
                dataset.add_frame({"observation.state": obs, "action": np.ones(2, np.float32), "task": "throw"})
            dataset.save_episode()
        dataset.finalize()
        dataset.push_to_hub()

        state = hub.repo_state("tester/lerobot")
        assert state["tags"] == {"v3.0": state["branches"]["main"]}
        stored = hub.list_files("tester/lerobot")
        assert stored["data/chunk-000/file-000.parquet"].lfs and "meta/info.json" in stored and "README.md" in stored

        pulled = LeRobotDataset("tester/lerobot", root=tmp_path / "pulled")
        assert pulled.revision == "v3.0" and len(pulled) == 8
        assert pulled[5]["observation.state"].tolist() == [1.0, 1.0, 1.0]
        cached = LeRobotDataset("tester/lerobot")  # default root: under the patched HF_LEROBOT_HOME
        assert Path(cached.root).is_relative_to(env.lerobot_home) and len(cached) == 8

    from lerobot.datasets import lerobot_dataset
    from lerobot.utils import constants as lerobot_constants

    restored = (lerobot_constants.HF_LEROBOT_HOME, lerobot_dataset.HF_LEROBOT_HUB_CACHE, lerobot_constants.HF_HOME)
    assert not any(Path(value).is_relative_to(env.hf_home) for value in restored)
