"""Publishing: `cgtl-dataset push` and `pull` against a Hub-protocol server on 127.0.0.1.

The console scripts run as a user runs them, pointed at the server by HF_ENDPOINT alone
(`support.hub_client`); the server runs here, so the tests look at what it stored.
"""

import hashlib
import shutil
import socket

import pytest

from cgtl_lr.datasets.hub import HubError, pull
from cgtl_lr.datasets.validate import validate_dataset
from cgtl_lr.scripts.dataset import main as dataset_cli
from support.hub_client import HubClient
from support.hub_server import LocalHub

TOKEN = "hf_cgtl_test_token"


def digest(root):
    """sha256 of every file of a dataset folder, by relative path."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and ".cache" not in p.parts}


@pytest.fixture
def hub(tmp_path):
    with LocalHub(tmp_path / "hub", require_token=True) as server:
        yield server


@pytest.fixture
def client(hub, tmp_path):
    return HubClient(hub.endpoint, tmp_path / "hf", TOKEN)


@pytest.fixture
def source(tiny_dataset, tmp_path):
    shutil.copytree(tiny_dataset[0], tmp_path / "local")
    return tmp_path / "local"


def succeeded(run):
    assert run.returncode == 0, run.stderr[-4000:]
    return run.stdout


def failed_in_one_line(run) -> str:
    """The error line of a run that failed as a bad input should: exit 1, no traceback."""
    assert run.returncode == 1, run.stdout[-2000:] + run.stderr[-4000:]
    assert "Traceback" not in run.stderr, run.stderr[-4000:]
    lines = [line for line in run.stderr.splitlines() if line.startswith("cgtl-dataset ")]
    assert len(lines) == 1, run.stderr[-4000:]
    return lines[0]


def test_push_to_main_and_a_branch_then_pull_a_tag_and_a_commit(source, hub, client, tmp_path):
    before = digest(source)
    out = succeeded(client.script("cgtl-dataset", "push", "--repo-id", "cgtl-test/sim_tiny", "--root",
                                  str(source), "--tag", "first-release", "--private"))
    assert digest(source) == before  # pushing only reads the local folder
    state = hub.store.repo_state("cgtl-test/sim_tiny")
    first = state["branches"]["main"]
    assert state["private"] is True and state["tags"] == {"v3.0": first, "first-release": first}
    assert f"to branch main at {first[:12]} (tags: v3.0, first-release)" in out
    stored = hub.store.list_files("cgtl-test/sim_tiny")
    videos = [p for p in stored if p.startswith("videos/")]
    assert videos and all(stored[p].lfs for p in videos)  # large binary files went through LFS
    assert hub.tokens_seen == [TOKEN]  # the token came from the usual place (HF_TOKEN)
    card = hub.store.read_file("cgtl-test/sim_tiny", "README.md").decode()
    assert "LeRobot" in card and "grasp-throw" in card and "observation.images.depth" in card
    assert "/api/validate-yaml" in [r.path for r in hub.requests]  # the card was checked here

    # A later change goes to a branch; the token travels by --token this time.
    (source / "meta" / "cgtl_objects.json").write_text("[]")
    env = client.env(HF_TOKEN=None)
    succeeded(client.script("cgtl-dataset", "push", "--repo-id", "cgtl-test/sim_tiny", "--root", str(source),
                            "--branch", "dev", "--tag", "v2", "--token", TOKEN, env=env))
    state = hub.store.repo_state("cgtl-test/sim_tiny")
    second = state["branches"]["dev"]
    assert second != first and state["branches"]["main"] == first
    assert state["tags"] == {"v3.0": second, "first-release": first, "v2": second}  # v3.0 follows the push
    assert "[]" not in hub.store.read_file("cgtl-test/sim_tiny", "meta/cgtl_objects.json").decode()
    assert hub.store.read_file("cgtl-test/sim_tiny", "meta/cgtl_objects.json", "dev") == b"[]"

    out = succeeded(client.script("cgtl-dataset", "pull", "--repo-id", "cgtl-test/sim_tiny", "--root",
                                  str(tmp_path / "pulled"), "--revision", "first-release"))
    assert f"pulled cgtl-test/sim_tiny@first-release into {tmp_path / 'pulled'}" in out
    got = digest(tmp_path / "pulled")
    for path, sha in before.items():
        if path != "README.md":  # the Hub's card is lerobot's (with our feature table)
            assert got[path] == sha, path
    assert validate_dataset(tmp_path / "pulled") == []
    assert (tmp_path / "pulled" / "README.md").read_text() == card

    succeeded(client.script("cgtl-dataset", "pull", "--repo-id", "cgtl-test/sim_tiny", "--root",
                            str(tmp_path / "new"), "--revision", second, "--token", TOKEN, env=env))
    assert (tmp_path / "new" / "meta" / "cgtl_objects.json").read_text() == "[]"
    assert validate_dataset(tmp_path / "new") == []


def test_failed_push_leaves_the_local_dataset_untouched_and_says_why(source, hub, client, tmp_path):
    before = digest(source)
    hub.faults.fail_next_commit = True
    line = failed_in_one_line(client.script("cgtl-dataset", "push", "--repo-id", "cgtl-test/broken",
                                            "--root", str(source)))
    assert line.startswith(f"cgtl-dataset push: push of {source} to cgtl-test/broken failed: HTTP 500")
    assert "injected commit failure" in line and line.endswith("the local dataset is unchanged")
    assert digest(source) == before
    assert len(hub.store.commit_history("cgtl-test/broken")) == 1  # created, but nothing committed

    line = failed_in_one_line(client.script("cgtl-dataset", "pull", "--repo-id", "cgtl-test/no_such_dataset",
                                            "--root", str(tmp_path / "nothing")))
    assert line.startswith("cgtl-dataset pull: pull of cgtl-test/no_such_dataset@main failed: HTTP 404")
    assert not (tmp_path / "nothing").exists()


def closed_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]  # nothing listens there once the probe is closed


def test_push_and_pull_to_an_unreachable_hub_fail_in_one_line(source, tmp_path):
    endpoint = f"http://127.0.0.1:{closed_port()}"
    client = HubClient(endpoint, tmp_path / "hf", TOKEN)
    before = digest(source)
    line = failed_in_one_line(client.script("cgtl-dataset", "push", "--repo-id", "cgtl-test/x", "--root",
                                            str(source)))
    assert f"cannot reach the Hub at {endpoint} (ConnectError" in line and "unchanged" in line
    assert digest(source) == before

    line = failed_in_one_line(client.script("cgtl-dataset", "pull", "--repo-id", "cgtl-test/x", "--root",
                                            str(tmp_path / "pulled")))
    assert f"cannot reach the Hub at {endpoint} (ConnectError" in line
    assert not (tmp_path / "pulled").exists()  # the folder pull created is gone


def test_pull_never_overwrites_a_local_dataset(tiny_dataset):
    with pytest.raises(HubError, match="already holds a dataset"):
        pull("cgtl-test/anything", tiny_dataset[0])


def test_pull_needs_a_root(capsys):
    assert dataset_cli(["pull", "--repo-id", "cgtl-test/anything"]) == 2
    assert "--root is required" in capsys.readouterr().err


def test_show_draws_an_attempt(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "attempt.png"
    assert dataset_cli(["show", "--repo-id", "local/tiny", "--root", str(tiny_dataset[0]),
                        "--index", "1", "--output", str(out)]) == 0
    from PIL import Image

    image = Image.open(out)
    assert image.size[0] > 800 and image.size[1] > 500
    assert len(set(image.convert("L").getdata())) > 50  # a picture, not a blank canvas


POLICY_ROUND_TRIP = """
import numpy as np
import torch
from cgtl_lr.policies.cgtl import METHOD_CONFIGS, POLICY_CLASSES

torch.manual_seed(0)
cfg = METHOD_CONFIGS["cgtl"](encoder_resolution=64, are_encoder_resolution=64, fusion_channels=32)
policy = POLICY_CLASSES["cgtl"](cfg).eval()
policy.push_to_hub("you/cgtl-policy", private=True)
pulled = POLICY_CLASSES["cgtl"].from_pretrained("you/cgtl-policy", cache_dir=ARGS["cache"]).eval()
mine, theirs = policy.state_dict(), pulled.state_dict()
rng = np.random.default_rng(0)
depth = np.zeros((224, 224, 1), np.float32)
depth[90:130, 80:140] = 0.03
obs = {"color": rng.integers(0, 256, (224, 224, 3), dtype=np.uint8), "depth": depth,
       "target": np.array([0.05, 0.65, -0.3]), "mass": np.array([0.05])}
a, b = policy.choose_grasp(obs), pulled.choose_grasp(obs)
emit({"keys": [list(mine), list(theirs)],
      "different": [name for name in mine if not torch.equal(mine[name], theirs[name])],
      "grasps": [[list(map(int, a.pixel)), int(a.rotation)], [list(map(int, b.pixel)), int(b.rotation)]]})
"""


def test_a_trained_policy_goes_to_the_hub_and_back(hub, client, tmp_path):
    """Every method is a lerobot PreTrainedPolicy: push_to_hub, then from_pretrained by repo id."""
    got = client.run(POLICY_ROUND_TRIP, cache=tmp_path / "cache")
    assert got["keys"][0] == got["keys"][1] and len(got["keys"][0]) > 10
    assert got["different"] == []
    assert got["grasps"][0] == got["grasps"][1]
    state = hub.store.repo_state("you/cgtl-policy", repo_type="model")
    assert state["private"] is True
    stored = hub.store.list_files("you/cgtl-policy", repo_type="model")
    assert stored["model.safetensors"].lfs and "config.json" in stored
