"""Publishing: push to and pull from a Hub-protocol server on 127.0.0.1, with the real client."""

import hashlib
import shutil

import pytest

from cgtl_lr.datasets.hub import HubError, pull, push
from cgtl_lr.datasets.validate import validate_dataset
from cgtl_lr.scripts.dataset import main as dataset_cli
from cgtl_lr.testing.hub_server import LocalHub, point_huggingface_hub_at

TOKEN = "hf_cgtl_test_token"


def digest(root):
    """sha256 of every file of a dataset folder, by relative path."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and ".cache" not in p.parts}


@pytest.fixture
def hub(tmp_path):
    with LocalHub(tmp_path / "hub", require_token=True) as server, \
            point_huggingface_hub_at(server.endpoint, token=TOKEN, hf_home=tmp_path / "hf"):
        yield server


def test_push_then_pull_gives_the_same_dataset(tiny_dataset, hub, tmp_path):
    source = tmp_path / "local"
    shutil.copytree(tiny_dataset[0], source)
    before = digest(source)
    result = push("cgtl-test/sim_tiny", source, tag="first-release", private=True)
    assert digest(source) == before  # pushing only reads the local folder
    assert result.tags == ["v3.0", "first-release"]
    state = hub.repo_state("cgtl-test/sim_tiny")
    assert state["private"] is True
    assert state["tags"]["v3.0"] == state["tags"]["first-release"] == state["branches"]["main"] == result.revision
    stored = hub.list_files("cgtl-test/sim_tiny")
    videos = [p for p in stored if p.startswith("videos/")]
    assert videos and all(stored[p].lfs for p in videos)  # large binary files went through LFS
    assert TOKEN in hub.tokens_seen  # the token came from the usual place (HF_TOKEN)

    pulled = pull("cgtl-test/sim_tiny", tmp_path / "pulled", revision="first-release")
    got = digest(pulled)
    for path, sha in before.items():
        if path == "README.md":
            continue  # the Hub's card is lerobot's (with our feature table), not the local file
        assert got[path] == sha, path
    assert validate_dataset(pulled) == []
    assert "observation.images.depth" in (pulled / "README.md").read_text()


def test_revision_resolves_to_the_tagged_snapshot(tiny_dataset, hub, tmp_path):
    source = tmp_path / "local"
    shutil.copytree(tiny_dataset[0], source)
    first = push("cgtl-test/versions", source, tag="v1").revision
    (source / "meta" / "cgtl_objects.json").write_text("[]")  # a later change
    second = push("cgtl-test/versions", source, tag="v2").revision
    assert first != second
    assert hub.resolve_revision("cgtl-test/versions", "v1") == first
    old = pull("cgtl-test/versions", tmp_path / "old", revision="v1")
    assert (old / "meta" / "cgtl_objects.json").read_text() != "[]"
    new = pull("cgtl-test/versions", tmp_path / "new", revision=second)
    assert (new / "meta" / "cgtl_objects.json").read_text() == "[]"


def test_failed_push_leaves_the_local_dataset_untouched_and_says_why(tiny_dataset, hub, tmp_path, capsys):
    source = tmp_path / "local"
    shutil.copytree(tiny_dataset[0], source)
    before = digest(source)
    hub.fail_next_commit = True
    code = dataset_cli(["push", "--repo-id", "cgtl-test/broken", "--root", str(source)])
    err = capsys.readouterr().err
    assert code == 1
    assert "push of" in err and "failed" in err and "HTTP 500" in err and "unchanged" in err
    assert digest(source) == before
    with pytest.raises(HubError, match="failed"):
        pull("cgtl-test/no_such_dataset", tmp_path / "nothing")
    assert not (tmp_path / "nothing").exists()


def test_pull_never_overwrites_a_local_dataset(tiny_dataset, hub, tmp_path):
    with pytest.raises(HubError, match="already holds a dataset"):
        pull("cgtl-test/anything", tiny_dataset[0])


def test_show_draws_an_attempt(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "attempt.png"
    assert dataset_cli(["show", "--repo-id", "local/tiny", "--root", str(tiny_dataset[0]),
                        "--index", "1", "--output", str(out)]) == 0
    from PIL import Image

    image = Image.open(out)
    assert image.size[0] > 800 and image.size[1] > 500
    assert len(set(image.convert("L").getdata())) > 50  # a picture, not a blank canvas


def test_a_trained_policy_goes_to_the_hub_and_back(hub, tmp_path):
    """Every method is a lerobot PreTrainedPolicy: push_to_hub, then from_pretrained by repo id."""
    import numpy as np
    import torch

    from cgtl_lr.policies.cgtl import METHOD_CONFIGS, POLICY_CLASSES

    torch.manual_seed(0)
    cfg = METHOD_CONFIGS["cgtl"](encoder_resolution=64, are_encoder_resolution=64, fusion_channels=32)
    policy = POLICY_CLASSES["cgtl"](cfg).eval()
    policy.push_to_hub("you/cgtl-policy", private=True)
    pulled = POLICY_CLASSES["cgtl"].from_pretrained("you/cgtl-policy", cache_dir=tmp_path / "cache").eval()
    for (name, a), b in zip(policy.state_dict().items(), pulled.state_dict().values()):
        assert torch.equal(a, b), name
    rng = np.random.default_rng(0)
    depth = np.zeros((224, 224, 1), np.float32)
    depth[90:130, 80:140] = 0.03
    obs = {"color": rng.integers(0, 256, (224, 224, 3), dtype=np.uint8), "depth": depth,
           "target": np.array([0.05, 0.65, -0.3]), "mass": np.array([0.05])}
    a, b = policy.choose_grasp(obs), pulled.choose_grasp(obs)
    assert (a.pixel, a.rotation) == (b.pixel, b.rotation)
