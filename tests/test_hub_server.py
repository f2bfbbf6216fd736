"""The test Hub (`support.hub_server.LocalHub`) driven by the real huggingface_hub client.

Every client runs in a subprocess that reaches the hub only through HF_ENDPOINT and the other
documented environment variables (`support.hub_client`); the hub runs here, so the tests look
at what it stored and what it was sent. Plain-HTTP checks of the server itself use httpx here.
"""

from __future__ import annotations

import hashlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from support.hub_client import TESTS_DIR, HubClient
from support.hub_server import FAULT_OPERATIONS, LocalHub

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


# -- accounts, repositories ----------------------------------------------------------------


def test_whoami_reaches_the_hub_through_hf_endpoint_and_hf_token(hub, client):
    me = client.run("from huggingface_hub import HfApi; emit(HfApi().whoami())")
    assert me["name"] == hub.username and me["auth"]["accessToken"]["role"] == "write"
    assert hub.tokens_seen == [TOKEN]
    assert [(r.method, r.path, r.status, r.token) for r in hub.requests] == [("GET", "/api/whoami-v2", 200, TOKEN)]


GUARD = """
from huggingface_hub import HfApi
from huggingface_hub.utils import get_session
plain = get_session().get("http://example.com/")
emit({"hub": HfApi().whoami()["name"], "http": [plain.status_code, plain.json()["error"]],
      "https": error_of(get_session().get, "https://huggingface.co/api/whoami-v2")})
"""


def test_a_client_reaches_the_hub_and_nothing_else(hub, client):
    got = client.run(GUARD)
    assert got["hub"] == hub.username
    assert "ProxyError" in got["https"]["types"]  # CONNECT huggingface.co:443: the hub answers 501
    assert got["http"] == [403, "LocalHub is not a proxy: refusing GET http://example.com/"]


TOKEN_MODES = """
from huggingface_hub import HfApi
HfApi().create_repo("tester/demo", repo_type="dataset")
emit({"anonymous": error_of(HfApi(token=False).list_repo_refs, "tester/demo", repo_type="dataset"),
      "other": error_of(HfApi(token="another-token").list_repo_refs, "tester/demo", repo_type="dataset")})
"""


def test_require_token_and_accepted_tokens_answer_401(tmp_path):
    with LocalHub(tmp_path / "hub", require_token=True) as hub:
        got = HubClient(hub.endpoint, tmp_path / "home", TOKEN).run(TOKEN_MODES)
        assert got["anonymous"]["status"] == 401 and "require_token" in got["anonymous"]["message"]
        assert got["other"] is None  # any token will do
        assert hub.tokens_seen == [TOKEN, "another-token"]
    with LocalHub(tmp_path / "hub2", accepted_tokens={TOKEN}) as hub:
        got = HubClient(hub.endpoint, tmp_path / "home", TOKEN).run(TOKEN_MODES)
        assert got["other"]["status"] == 401 and "Invalid credentials" in got["other"]["message"]
        assert "RepositoryNotFoundError" not in got["other"]["types"]
        assert got["anonymous"] is None  # a public repo, no token required


REPOS = """
from pathlib import Path
from huggingface_hub import HfApi, hf_hub_download
api, anonymous, repo, user = HfApi(), HfApi(token=False), "tester/demo", ARGS["user"]
url = api.create_repo(repo, repo_type="dataset", private=True)
out = {"url": [url.repo_id, url.repo_type, str(url)], "private": api.dataset_info(repo).private}
api.create_repo("tester/public", repo_type="dataset", private=False)
out["public"] = api.dataset_info("tester/public").private
out["again"] = error_of(api.create_repo, repo, repo_type="dataset")
out["exist_ok"] = api.create_repo(repo, repo_type="dataset", exist_ok=True).repo_id
info = api.dataset_info(repo, files_metadata=True)
out["siblings"], out["sha"] = [s.rfilename for s in info.siblings], info.sha
out["hidden"] = error_of(anonymous.dataset_info, repo)
api.update_repo_settings(repo, repo_type="dataset", private=False)
out["visible"] = anonymous.dataset_info(repo).private
model = api.create_repo("my-model")
out["model"] = [model.repo_id, model.repo_type, api.model_info(f"{user}/my-model").id]
api.upload_file(path_or_fileobj=b"{}", path_in_repo="config.json", repo_id=f"{user}/my-model")
out["config"] = Path(hf_hub_download(f"{user}/my-model", "config.json")).read_text()
api.delete_repo("tester/public", repo_type="dataset")
out["deleted_again"] = error_of(api.delete_repo, "tester/public", repo_type="dataset")
emit(out)
"""


def test_create_repo_private_flag_exist_ok_settings_and_delete(hub, client):
    got = client.run(REPOS, user=hub.username)
    assert got["url"] == [REPO, "dataset", f"{hub.endpoint}/datasets/{REPO}"]
    assert got["private"] is True and got["public"] is False
    assert got["again"]["status"] == 409 and got["exist_ok"] == REPO
    # A new repo starts, as on the Hub, with one commit holding .gitattributes.
    assert got["siblings"] == [".gitattributes"] and len(hub.store.commit_history(REPO)) == 1
    # Private repos are invisible to anonymous callers; settings flip visibility.
    assert "RepositoryNotFoundError" in got["hidden"]["types"]
    assert got["visible"] is False and hub.store.repo_state(REPO)["private"] is False
    # Models use the un-prefixed URL space; repo ids without namespace go to the user.
    assert got["model"] == [f"{hub.username}/my-model", "model", f"{hub.username}/my-model"]
    assert got["config"] == "{}"
    assert ("HEAD", f"/{hub.username}/my-model/resolve/main/config.json") in [(r.method, r.path) for r in hub.requests]
    assert not hub.store.exists("tester/public")
    assert "RepositoryNotFoundError" in got["deleted_again"]["types"]
    assert hub.store.resolve_revision(REPO) == got["sha"]


# -- uploads and downloads -----------------------------------------------------------------

ROUND_TRIP = """
from pathlib import Path
from huggingface_hub import HfApi, snapshot_download
api, repo = HfApi(), "tester/demo"
siblings = {s.rfilename: s for s in api.dataset_info(repo, files_metadata=True).siblings}
big, info = siblings[ARGS["big"]], siblings["meta/info.json"]
emit({
    "sha": api.dataset_info(repo).sha,
    "big": [big.lfs.sha256, big.size], "info": [info.lfs, info.size],
    "files": sorted(api.list_repo_files(repo, repo_type="dataset")),
    "exists": [api.file_exists(repo, ARGS["big"], repo_type="dataset"),
               api.file_exists(repo, "nope.txt", repo_type="dataset")],
    "local_dir": snapshot_download(repo, repo_type="dataset", local_dir=ARGS["local_dir"]),
    "cached": snapshot_download(repo, repo_type="dataset", allow_patterns="meta/*"),
    "again": api.upload_folder(repo_id=repo, repo_type="dataset", folder_path=ARGS["folder"]).oid,
})
"""


def test_upload_folder_goes_through_lfs_and_snapshot_round_trips(hub, client, tmp_path):
    files, commit_oid = push_folder(client, tmp_path, private=True)
    big_sha = hashlib.sha256(files[BIG]).hexdigest()
    stored = hub.store.list_files(REPO)
    assert commit_oid == hub.store.resolve_revision(REPO)
    assert set(stored) == set(files) | {".gitattributes"}
    assert {path: info.lfs for path, info in stored.items() if path in files} == {
        "meta/info.json": False, "meta/tasks.jsonl": False, "README.md": False,
        "data/chunk-000/file-000.parquet": True,  # binary extension
        BIG: True,  # above the 1 MiB threshold
    }
    assert stored[BIG].sha256 == big_sha and stored[BIG].size == 1_500_000
    assert all(hub.store.read_file(REPO, path) == data for path, data in files.items())
    # The client used the classic LFS path (batch API + PUT + verify), not Xet.
    calls = [(r.method, r.path) for r in hub.requests]
    assert ("POST", f"/datasets/{REPO}.git/info/lfs/objects/batch") in calls
    assert sum(method == "PUT" for method, _ in calls) == 2
    assert not any("xet" in path for _, path in calls)
    parquet_sha = hashlib.sha256(files["data/chunk-000/file-000.parquet"]).hexdigest()
    assert sorted(hub.store.lfs_uploads) == sorted([big_sha, parquet_sha])

    got = client.run(ROUND_TRIP, big=BIG, local_dir=tmp_path / "dl", folder=tmp_path / "src")
    assert got["sha"] == commit_oid
    assert got["big"] == [big_sha, 1_500_000] and got["info"] == [None, len(files["meta/info.json"])]
    assert got["files"] == sorted(stored) and got["exists"] == [True, False]
    downloaded = local_files(Path(got["local_dir"]))
    assert set(downloaded) == set(files) | {".gitattributes"}
    assert all(downloaded[path] == data for path, data in files.items())
    # Cache mode stays inside HF_HOME's hub cache, under the commit id.
    snapshot = Path(got["cached"])
    assert snapshot.is_relative_to(client.home / "hub") and snapshot.name == commit_oid
    assert (snapshot / "meta/info.json").read_bytes() == files["meta/info.json"]
    assert not (snapshot / BIG).exists()
    # Re-uploading unchanged content is detected through preupload oids: no new commit.
    assert got["again"] == commit_oid


REFS = """
from pathlib import Path
from huggingface_hub import HfApi, hf_hub_download, snapshot_download
api, repo = HfApi(), "tester/demo"
api.create_tag(repo, tag="v3.0", repo_type="dataset", tag_message="release")
api.create_branch(repo, branch="dev", repo_type="dataset")
refs = api.list_repo_refs(repo, repo_type="dataset")
out = {"branches": sorted([b.name, b.ref, b.target_commit] for b in refs.branches),
       "tags": [[t.name, t.ref, t.target_commit] for t in refs.tags], "converts": refs.converts}
out["second"] = api.upload_file(path_or_fileobj=b'{"codebase_version": "v3.0", "fps": 30}\\n',
                                path_in_repo="meta/info.json", repo_id=repo, repo_type="dataset",
                                commit_message="Change fps").oid
read = lambda **kw: Path(hf_hub_download(repo, "meta/info.json", repo_type="dataset", **kw)).read_text()
out["tagged"], out["latest"], out["by_sha"] = read(revision="v3.0"), read(), read(revision=ARGS["first"])
at_tag = Path(snapshot_download(repo, repo_type="dataset", revision="v3.0", local_dir=ARGS["tag_dir"]))
out["at_tag"] = (at_tag / "meta/info.json").read_text()
out["resolved"] = [api.dataset_info(repo, revision=r).sha for r in ("v3.0", "dev", "refs/heads/main")]
out["resolve_revision"] = api.resolve_revision(repo, repo_type="dataset", revision="v3.0").resolved
out["commits"] = [c.commit_id for c in api.list_repo_commits(repo, repo_type="dataset")][:2]
out["dev_commit"] = api.upload_file(path_or_fileobj=b"dev only\\n", path_in_repo="DEV.txt", repo_id=repo,
                                    repo_type="dataset", revision="dev").oid
emit(out)
"""

REF_CONFLICTS = """
from huggingface_hub import HfApi
api, repo = HfApi(), "tester/demo"
out = {"tag_again": error_of(api.create_tag, repo, tag="v3.0", repo_type="dataset")}
api.create_tag(repo, tag="v3.0", repo_type="dataset", exist_ok=True)
api.create_branch(repo, branch="dev", repo_type="dataset", exist_ok=True)
api.delete_tag(repo, tag="v3.0", repo_type="dataset")
out["delete_again"] = error_of(api.delete_tag, repo, tag="v3.0", repo_type="dataset")
api.delete_branch(repo, branch="dev", repo_type="dataset")
out["branches"] = [b.name for b in api.list_repo_refs(repo, repo_type="dataset").branches]
emit(out)
"""


def test_tags_branches_and_revision_pinned_downloads(hub, client, tmp_path):
    files, first = push_folder(client, tmp_path)
    got = client.run(REFS, first=first, tag_dir=tmp_path / "tag")
    assert got["branches"] == [["dev", "refs/heads/dev", first], ["main", "refs/heads/main", first]]
    assert got["tags"] == [["v3.0", "refs/tags/v3.0", first]] and got["converts"] == []
    second = got["second"]
    assert second != first
    # A later commit on main changes a file; the tag and the commit id keep the old content.
    old = files["meta/info.json"].decode()
    assert got["tagged"] == got["by_sha"] == got["at_tag"] == old
    assert got["latest"].endswith('"fps": 30}\n')
    assert got["resolved"] == [first, first, second] and got["resolve_revision"] == first
    assert got["commits"] == [second, first]
    # Branches move independently.
    assert hub.store.repo_state(REPO)["branches"] == {"main": second, "dev": got["dev_commit"]}
    assert "DEV.txt" not in hub.store.list_files(REPO) and "DEV.txt" in hub.store.list_files(REPO, "dev")

    got = client.run(REF_CONFLICTS)
    assert got["tag_again"]["status"] == 409
    assert "RevisionNotFoundError" in got["delete_again"]["types"]
    assert got["branches"] == ["main"] and hub.store.repo_state(REPO)["tags"] == {}


MISSING = """
from huggingface_hub import HfApi, hf_hub_download, snapshot_download
api, repo = HfApi(), "tester/demo"
get = lambda *a, **kw: hf_hub_download(*a, repo_type="dataset", **kw)
emit({
    "repo": [error_of(api.dataset_info, "tester/missing"),
             error_of(api.list_repo_refs, "tester/missing", repo_type="dataset"),
             error_of(get, "tester/missing", "x.json")],
    "repo_exists": api.repo_exists("tester/missing", repo_type="dataset"),
    "revision": [error_of(api.dataset_info, repo, revision="v9.9"),
                 error_of(get, repo, "meta/info.json", revision="v9.9"),
                 error_of(api.list_repo_files, repo, repo_type="dataset", revision="refs/convert/parquet"),
                 error_of(get, repo, "meta/info.json", revision="refs/convert/parquet"),
                 error_of(snapshot_download, repo, repo_type="dataset", revision="v9.9",
                          local_dir=ARGS["local_dir"])],
    "revision_exists": [api.revision_exists(repo, "v9.9", repo_type="dataset"),
                        api.revision_exists(repo, "main", repo_type="dataset")],
    "entry": [error_of(get, repo, "meta/nope.json"),
              error_of(lambda: list(api.list_repo_tree(repo, "no/such/folder", repo_type="dataset"))),
              error_of(api.delete_file, "meta/nope.json", repo_id=repo, repo_type="dataset")],
    "paths_info": api.get_paths_info(repo, ["meta/nope.json"], repo_type="dataset"),
})
"""


def test_missing_repo_revision_and_entry_raise_client_exceptions(hub, client, tmp_path):
    push_folder(client, tmp_path)
    got = client.run(MISSING, local_dir=tmp_path / "x")
    assert all("RepositoryNotFoundError" in error["types"] for error in got["repo"])
    assert got["repo_exists"] is False
    assert all("RevisionNotFoundError" in error["types"] for error in got["revision"])
    assert f"/datasets/{REPO}/resolve/refs%2Fconvert%2Fparquet/meta/info.json" in [r.path for r in hub.requests]
    assert got["revision_exists"] == [False, True]
    assert all("EntryNotFoundError" in error["types"] for error in got["entry"])
    assert got["paths_info"] == []


TREE = """
from huggingface_hub import HfApi
api, repo = HfApi(), "tester/demo"
entries = list(api.list_repo_tree(repo, repo_type="dataset", recursive=True))
infos = api.get_paths_info(repo, ["meta", "data/chunk-000/file-000.parquet", "missing"],
                           repo_type="dataset", expand=True)
parquet = [i for i in infos if i.path.endswith(".parquet")][0]
emit({"files": sorted(e.path for e in entries if hasattr(e, "size")),
      "folders": sorted(e.path for e in entries if hasattr(e, "tree_id")),
      "top": sorted(e.path for e in api.list_repo_tree(repo, repo_type="dataset")),
      "meta": sorted(e.path for e in api.list_repo_tree(repo, "meta", repo_type="dataset")),
      "infos": sorted(i.path for i in infos),
      "parquet": [parquet.lfs.sha256, parquet.last_commit.oid]})
"""


def test_tree_paths_info_and_pagination(hub, client, tmp_path):
    hub.tree_page_size = 2
    files, commit = push_folder(client, tmp_path)
    got = client.run(TREE)
    assert len([r for r in hub.requests if "/tree/" in r.path]) > 3  # the client followed Link: rel="next"
    assert got["files"] == sorted(set(files) | {".gitattributes"})
    assert got["folders"] == ["data", "data/chunk-000", "meta", "videos", "videos/observation.images.top",
                              "videos/observation.images.top/chunk-000"]
    assert got["top"] == [".gitattributes", "README.md", "data", "meta", "videos"]
    assert got["meta"] == ["meta/info.json", "meta/tasks.jsonl"]
    assert got["infos"] == ["data/chunk-000/file-000.parquet", "meta"]
    assert got["parquet"] == [hashlib.sha256(files["data/chunk-000/file-000.parquet"]).hexdigest(), commit]


DELETIONS = """
from pathlib import Path
from huggingface_hub import HfApi
api, repo = HfApi(), "tester/demo"
(Path(ARGS["folder"]) / "meta" / "tasks.jsonl").unlink()
api.upload_folder(repo_id=repo, repo_type="dataset", folder_path=ARGS["folder"], delete_patterns="meta/*")
api.delete_folder("videos", repo_id=repo, repo_type="dataset")
emit(None)
"""


def test_delete_patterns_and_folder_deletion(hub, client, tmp_path):
    push_folder(client, tmp_path)
    client.run(DELETIONS, folder=tmp_path / "src")
    stored = hub.store.list_files(REPO)
    assert "meta/tasks.jsonl" not in stored and "meta/info.json" in stored
    assert not any(path.startswith("videos/") for path in stored) and ".gitattributes" in stored
    assert len(hub.store.commit_history(REPO)) == 4


def test_download_headers_and_range_requests(hub, client, tmp_path):
    files, commit = push_folder(client, tmp_path)
    url = f"{hub.endpoint}/datasets/{REPO}/resolve/main/{BIG}"
    with httpx.Client() as http:
        head = http.head(url)
        assert head.status_code == 200 and head.headers["X-Repo-Commit"] == commit
        assert head.headers["X-Linked-Etag"] == f'"{hashlib.sha256(files[BIG]).hexdigest()}"'
        assert head.headers["X-Linked-Size"] == head.headers["Content-Length"] == "1500000"
        part = http.get(url, headers={"Range": "bytes=10-19"})
        assert part.status_code == 206 and part.content == files[BIG][10:20]
        assert part.headers["Content-Range"] == "bytes 10-19/1500000"
        assert http.get(url, headers={"Range": "bytes=-5"}).content == files[BIG][-5:]
        assert http.get(url, headers={"Range": "bytes=2000000-"}).status_code == 416
        regular = http.head(f"{hub.endpoint}/datasets/{REPO}/resolve/main/meta/info.json")
        assert regular.headers["ETag"].strip('"') == hub.store.list_files(REPO)["meta/info.json"].oid
        assert "X-Linked-Etag" not in regular.headers
        missing = http.get(f"{hub.endpoint}/datasets/{REPO}/resolve/main/nope")
        assert missing.status_code == 404 and missing.headers["X-Error-Code"] == "EntryNotFound"
        assert missing.json() == {"error": "Entry not found: 'nope'"}


# -- fault injection -----------------------------------------------------------------------

UPLOAD = """
from huggingface_hub import HfApi
emit(error_of(HfApi().upload_folder, repo_id="tester/demo", repo_type="dataset", folder_path=ARGS["folder"]))
"""


def test_fail_next_commit_raises_once_and_leaves_main_unchanged(hub, client, tmp_path):
    files, first = push_folder(client, tmp_path)
    (tmp_path / "src" / "meta" / "info.json").write_bytes(b'{"changed": true}\n')
    (tmp_path / "src" / "extra.bin").write_bytes(os.urandom(1_200_000))
    hub.faults.fail_next_commit = True
    assert hub.faults.fail_next_commit
    error = client.run(UPLOAD, folder=tmp_path / "src")
    assert error["status"] == 500 and "injected commit failure" in error["message"]
    assert not hub.faults.fail_next_commit  # one-shot
    assert hub.store.resolve_revision(REPO) == first
    assert hub.store.read_file(REPO, "meta/info.json") == files["meta/info.json"]
    assert "extra.bin" not in hub.store.list_files(REPO)
    assert client.run(UPLOAD, folder=tmp_path / "src") is None  # the retry goes through
    assert hub.store.read_file(REPO, "meta/info.json") == b'{"changed": true}\n'


FAILING_UPLOADS = """
from huggingface_hub import HfApi
api = HfApi()
emit({"folder": error_of(api.upload_folder, repo_id="tester/demo", repo_type="dataset", folder_path=ARGS["folder"]),
      "file": error_of(api.upload_file, path_or_fileobj=b"x\\n", path_in_repo="x.txt", repo_id="tester/demo",
                       repo_type="dataset")})
"""


def test_fail_uploads_blocks_lfs_and_commits(hub, client, tmp_path):
    _, first = push_folder(client, tmp_path)
    (tmp_path / "src" / "new.bin").write_bytes(os.urandom(1_100_000))
    hub.faults.fail_uploads = True
    got = client.run(FAILING_UPLOADS, folder=tmp_path / "src")
    folder = got["folder"] if got["folder"]["status"] else got["folder"]["cause"]  # may come wrapped
    assert folder["status"] == 507 and "fail_uploads" in folder["message"]
    assert got["file"]["status"] == 507  # regular files only: fails at the commit
    assert hub.store.resolve_revision(REPO) == first
    hub.faults.fail_uploads = False
    assert hub.faults.pending() == {}
    assert client.run(UPLOAD, folder=tmp_path / "src") is None
    assert "new.bin" in hub.store.list_files(REPO)


def test_inject_fault_counts_down_and_checks_its_arguments(hub, client):
    client.run('from huggingface_hub import HfApi; emit(HfApi().create_repo("tester/demo", repo_type="dataset"))')
    hub.faults.inject("refs", status=503, message="refs are down", count=2)
    assert hub.faults.pending() == {"refs": 2}
    with httpx.Client() as http:
        answers = [http.get(f"{hub.endpoint}/api/datasets/{REPO}/refs") for _ in range(3)]
    assert [a.status_code for a in answers] == [503, 503, 200] and answers[0].json() == {"error": "refs are down"}
    with pytest.raises(ValueError, match="unknown operation 'no-such-operation'"):
        hub.faults.inject("no-such-operation")
    with pytest.raises(ValueError, match="count must be >= 1"):
        hub.faults.inject("commit", count=0)
    assert {"commit", "lfs_upload"} <= FAULT_OPERATIONS


# -- server behaviour: concurrency, shutdown, logging, loopback, restart, CLI --------------

CONCURRENT = """
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from huggingface_hub import HfApi, hf_hub_download
api, repo = HfApi(), "tester/demo"
api.create_repo(repo, repo_type="dataset")
commit = lambda i: api.upload_file(path_or_fileobj=f"file {i}\\n".encode(), path_in_repo=f"f{i}.txt",
                                   repo_id=repo, repo_type="dataset").oid
read = lambda i: Path(hf_hub_download(repo, f"f{i}.txt", repo_type="dataset")).read_text()
with ThreadPoolExecutor(max_workers=8) as pool:
    oids = list(pool.map(commit, range(8)))
    emit({"oids": oids, "contents": list(pool.map(read, range(8)))})
"""


def test_concurrent_commits_and_downloads(hub, client):
    got = client.run(CONCURRENT)
    assert len(set(got["oids"])) == 8
    assert got["contents"] == [f"file {i}\n" for i in range(8)]
    history = [c["id"] for c in hub.store.commit_history(REPO)]
    assert len(history) == 9 and set(got["oids"]) <= set(history)  # serialized: no commit lost


def test_stop_returns_promptly_joins_threads_and_closes_port(tmp_path):
    before = set(threading.enumerate())
    hub = LocalHub(tmp_path / "hub").start()
    port = hub.port
    idle = socket.create_connection(("127.0.0.1", port))  # connected, never sends a byte
    with httpx.Client() as http:  # keep-alive connections stay open while the hub stops
        for _ in range(3):
            assert http.get(f"{hub.endpoint}/api/datasets/a/b/refs").status_code == 404
        started = time.monotonic()
        hub.stop()
        assert time.monotonic() - started < 3
    idle.close()
    assert not hub.is_running
    assert set(threading.enumerate()) <= before
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1).close()
    hub.stop()  # idempotent


def test_quiet_by_default_and_verbose_on_request(tmp_path, capfd):
    with LocalHub(tmp_path / "quiet") as hub, httpx.Client() as http:
        http.get(f"{hub.endpoint}/api/whoami-v2")
        http.get(f"{hub.endpoint}/nothing/here")
    assert capfd.readouterr().err == ""
    with LocalHub(tmp_path / "loud", verbose=True) as hub, httpx.Client() as http:
        http.get(f"{hub.endpoint}/api/whoami-v2")
    assert "GET /api/whoami-v2" in capfd.readouterr().err


def test_binds_only_to_loopback(tmp_path):
    for host in ("0.0.0.0", "192.168.1.10", "example.com"):
        with pytest.raises(ValueError, match="loopback"):
            LocalHub(tmp_path / "hub", host=host)


def test_state_persists_across_restart(tmp_path):
    keep = """
    from huggingface_hub import HfApi
    HfApi().create_repo("tester/demo", repo_type="dataset")
    emit(HfApi().upload_file(path_or_fileobj=b"kept\\n", path_in_repo="kept.txt", repo_id="tester/demo",
                             repo_type="dataset").oid)
    """
    with LocalHub(tmp_path / "hub") as hub:
        oid = HubClient(hub.endpoint, tmp_path / "home", TOKEN).run(keep)
    with LocalHub(tmp_path / "hub") as hub:
        assert hub.store.resolve_revision(REPO) == oid
        assert hub.store.read_file(REPO, "kept.txt") == b"kept\n"


def start_cli(root: Path, ignore_sigint: bool = False) -> tuple[subprocess.Popen, str]:
    """Start ``python -m support.hub_server``; with `ignore_sigint`, the way a shell starts a
    background job: SIGINT ignored, a disposition the child inherits."""
    env = {**os.environ, "PYTHONPATH": str(TESTS_DIR)}
    argv = [sys.executable, "-m", "support.hub_server", "--root", str(root), "--port", "0", "--quiet"]
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if ignore_sigint else None
    try:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    finally:
        if ignore_sigint:
            signal.signal(signal.SIGINT, previous)
    line = proc.stdout.readline()
    if not line.startswith("LocalHub serving"):
        proc.kill()
        pytest.fail(line + proc.communicate()[1])
    return proc, line.rsplit(" at ", 1)[1].strip()


def test_command_line_server_answers_and_refuses_a_remote_host(tmp_path):
    proc, endpoint = start_cli(tmp_path / "cli")
    try:
        assert endpoint.startswith("http://127.0.0.1:")
        answer = httpx.get(f"{endpoint}/api/whoami-v2", headers={"Authorization": f"Bearer {TOKEN}"})
        assert answer.json()["name"] == "localhub-user"
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "LocalHub stopping (SIGINT)" in out
    bad = subprocess.run([sys.executable, "-m", "support.hub_server", "--root", str(tmp_path / "x"), "--host",
                          "0.0.0.0"], env={**os.environ, "PYTHONPATH": str(TESTS_DIR)}, capture_output=True,
                         text=True, timeout=30)
    assert bad.returncode == 2 and "--host: LocalHub binds only to loopback" in bad.stderr
    assert "Traceback" not in bad.stderr


def closed_by_peer(connection: socket.socket) -> bool:
    connection.settimeout(5)
    try:
        return connection.recv(1) == b""
    except ConnectionResetError:
        return True


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_command_line_server_stops_within_seconds_with_an_idle_client(tmp_path, signum):
    proc, endpoint = start_cli(tmp_path / "cli", ignore_sigint=True)
    port = int(endpoint.rsplit(":", 1)[1])
    try:
        with socket.create_connection(("127.0.0.1", port)) as idle, httpx.Client() as http:
            assert http.get(f"{endpoint}/api/datasets/a/b/refs").status_code == 404  # a kept-alive one too
            time.sleep(0.2)  # both connections are being served
            started = time.monotonic()
            proc.send_signal(signum)
            out, err = proc.communicate(timeout=10)
            elapsed = time.monotonic() - started
            assert closed_by_peer(idle)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert f"LocalHub stopping ({signal.Signals(signum).name})" in out
    assert elapsed < 5, f"took {elapsed:.1f} s to stop"


# -- lerobot's own Hub usage ---------------------------------------------------------------

LEROBOT = """
from pathlib import Path
import numpy as np
from huggingface_hub import HfApi
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.utils import get_safe_version
api = HfApi()
api.create_repo("tester/versions", repo_type="dataset")
api.create_tag("tester/versions", tag="v3.0", repo_type="dataset")
out = {"safe": [get_safe_version("tester/versions", "v3.0"), get_safe_version("tester/versions", "v3.1")]}
features = {"observation.state": {"dtype": "float32", "shape": (3,), "names": None},
            "action": {"dtype": "float32", "shape": (2,), "names": None}}
dataset = LeRobotDataset.create("tester/lerobot", fps=10, features=features, root=ARGS["local"], use_videos=False)
for _episode in range(2):
    for i in range(4):
        dataset.add_frame({"observation.state": np.full(3, i, np.float32), "action": np.ones(2, np.float32),
                           "task": "throw"})
    dataset.save_episode()
dataset.finalize()
# Not dataset.push_to_hub(): its card upload validates the card at https://huggingface.co.
api.create_repo("tester/lerobot", repo_type="dataset")
api.upload_folder(repo_id="tester/lerobot", repo_type="dataset", folder_path=ARGS["local"])
api.create_tag("tester/lerobot", tag="v3.0", repo_type="dataset")
pulled = LeRobotDataset("tester/lerobot", root=ARGS["pulled"])
cached = LeRobotDataset("tester/lerobot")  # default root: under HF_HOME/lerobot
out.update(revision=pulled.revision, lengths=[len(pulled), len(cached)], root=str(cached.root),
           state=pulled[5]["observation.state"].tolist())
emit(out)
"""


@pytest.mark.slow
def test_lerobot_get_safe_version_and_dataset_download(hub, client, tmp_path):
    got = client.run(LEROBOT, local=tmp_path / "local", pulled=tmp_path / "pulled")
    assert got["safe"] == ["v3.0", "v3.0"]  # v3.1 falls back to the latest compatible minor
    assert any(r.path == "/api/datasets/tester/versions/refs" and r.token == TOKEN for r in hub.requests)
    stored = hub.store.list_files("tester/lerobot")
    assert stored["data/chunk-000/file-000.parquet"].lfs and "meta/info.json" in stored
    assert got["revision"] == "v3.0" and got["lengths"] == [8, 8]
    assert got["state"] == [1.0, 1.0, 1.0]
    assert Path(got["root"]).is_relative_to(client.home / "lerobot")
