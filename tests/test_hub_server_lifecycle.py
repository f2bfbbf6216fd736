"""The test Hub's faults, concurrency, shutdown, logging and command line."""

from __future__ import annotations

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
from support.hub_testing import REPO, TOKEN, client, hub, push_folder  # noqa: F401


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

