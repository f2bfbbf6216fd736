"""The test Hub (`support.hub_server.LocalHub`) driven by the real huggingface_hub client.

Every client runs in a subprocess that reaches the hub only through HF_ENDPOINT and the other
documented environment variables (`support.hub_client`); the hub runs here, so the tests look
at what it stored and what it was sent. Plain-HTTP checks of the server itself use httpx here.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import httpx
import pytest

from support.hub_client import HubClient
from support.hub_server import LocalHub

from support.hub_testing import BIG, REPO, TOKEN, client, hub, local_files, push_folder  # noqa: F401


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
