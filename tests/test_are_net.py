"""ARE-Net: shapes, the masked loss, training from a recorded dataset, LTR."""

import json

import numpy as np
import pytest
import torch

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.loading import Attempts
from cgtl_lr.learning.are_net import (AreNetTrainConfig, DatasetRef, evaluate_are_net, k_labels,
                                      labelled_attempts, landing_errors, object_level_errors,
                                      throw_labels_of, train_are_net)
from cgtl_lr.physics import drag_coefficient
from cgtl_lr.policies.are_net import AreNetConfig, AreNetPolicy, masked_smooth_l1


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return AreNetPolicy(AreNetConfig(device="cpu"))


def test_arc_map_has_the_input_resolution_and_bounded_k(net):
    color = torch.rand(2, 3, 224, 224)
    depth = torch.rand(2, 1, 224, 224) * 0.05
    arc = net.arc_map(color, depth, torch.tensor([0.02, 0.15]))
    assert arc.shape == (2, 1, 224, 224)
    assert float(arc.min()) >= 0 and float(arc.max()) <= net.config.k_max
    assert net.image_features(color, depth).shape == (2, 1024, 4, 4)  # k_u: 4 x 4 at the default 112 px


def test_mass_changes_the_prediction(net):
    color, depth = torch.rand(1, 3, 224, 224), torch.zeros(1, 1, 224, 224)
    light = net.arc_map(color, depth, torch.tensor([0.01]))
    heavy = net.arc_map(color, depth, torch.tensor([0.20]))
    assert not torch.allclose(light, heavy)


def test_masked_loss_gives_zero_gradient_outside_the_mask(net):
    color = torch.rand(1, 3, 224, 224)
    depth = torch.rand(1, 1, 224, 224) * 0.05
    arc = net.arc_map(color, depth, torch.tensor([0.05]))
    leaf = arc.detach().requires_grad_(True)
    mask = torch.zeros_like(leaf)
    mask[..., 100:120, 80:90] = 1
    loss = masked_smooth_l1(leaf, torch.tensor([0.3]), mask, delta=0.01)
    loss.backward()
    assert float(loss) > 0
    assert torch.all(leaf.grad[mask == 0] == 0)
    assert torch.all(leaf.grad[mask == 1] != 0)


def test_smooth_l1_is_eq8():
    pred = torch.full((1, 1, 2, 2), 0.05)
    mask = torch.ones_like(pred)
    small = masked_smooth_l1(pred, torch.tensor([0.055]), mask, delta=0.01)  # |d| < delta
    large = masked_smooth_l1(pred, torch.tensor([0.10]), mask, delta=0.01)
    assert float(small) == pytest.approx(0.5 * 0.005**2)
    assert float(large) == pytest.approx(0.01 * (0.05 - 0.005))


def test_loss_per_mass_measures_the_error_in_k_over_m():
    pred = torch.full((2, 1, 2, 2), 0.05)
    mask = torch.ones_like(pred)
    target = torch.tensor([0.052, 0.052])  # the same error in k for a light and a heavy object
    scale = torch.tensor([0.1, 1.0])  # 10 g and 100 g at mass_scale 0.1 kg
    light = masked_smooth_l1(pred[:1], target[:1], mask[:1], delta=0.01, scale=scale[:1])
    heavy = masked_smooth_l1(pred[1:], target[1:], mask[1:], delta=0.01, scale=scale[1:])
    assert float(heavy) == pytest.approx(0.5 * 0.002**2)
    assert float(light) == pytest.approx(0.01 * (0.02 - 0.005))  # 0.02 in k / (m / 0.1 kg): linear
    assert float(light) > 50 * float(heavy)


def test_k_labels_explain_the_recorded_throws(tiny_dataset):
    attempts, labels, info = labelled_attempts(tiny_dataset[0], with_images=False)
    assert info["labelled"] == len(labels) >= 1
    assert info["labelled"] + info["excluded"] == info["thrown_and_seen"]
    assert np.all(np.isfinite(labels)) and np.all(labels >= 0)
    # Plugging k-bar back into PE-AD reproduces the detected landing distance.
    assert np.allclose(landing_errors(labels, attempts), 0.0, atol=1e-6)
    k, _ = k_labels(attempts)
    assert np.allclose(k, labels)


def test_touch_downs_beside_the_throw_line_are_not_labelled(tiny_dataset):
    attempts, labels, info = labelled_attempts(tiny_dataset[0], with_images=False)
    lateral = throw_labels_of(attempts).lateral_error
    cut = float(np.median(np.abs(lateral)))  # about half of them lie farther beside the line
    kept, kept_labels, kept_info = labelled_attempts(tiny_dataset[0], with_images=False, max_lateral=cut)
    beside = int(np.sum(np.abs(lateral) > cut))
    assert beside >= 1 and kept_info["labelled"] == info["labelled"] - beside
    assert kept_info["reasons"][f"BESIDE_THE_THROW_LINE_BY_OVER_{cut:g}_M"] == beside
    assert kept_info["labelled"] + kept_info["excluded"] == kept_info["thrown_and_seen"]
    # the throws kept keep their labels
    assert np.allclose(kept_labels, labels[np.abs(lateral) <= cut])
    assert set(kept.index) == set(attempts.index[np.abs(lateral) <= cut])


def test_object_level_errors_measure_the_distance_to_each_objects_label():
    ids = np.array([0, 0, 0, 1, 1, 1, 0, 1])
    labels = np.array([0.01, 0.02, 0.03, 0.07, 0.08, 0.09, 0.02, 0.08])
    attempts = Attempts(np.arange(8), {"sim.object_id": ids[:, None]}, {})
    train, test = np.arange(6), np.array([6, 7])
    exact = object_level_errors(attempts, labels, train, test, np.array([0.02, 0.08]))
    assert exact == {"test_throws": 2, "median_error": 0.0, "median_error_of_the_median_label": pytest.approx(0.03)}
    swapped = object_level_errors(attempts, labels, train, test, np.array([0.08, 0.02]))
    assert swapped["median_error"] == pytest.approx(0.06)
    no_ids = Attempts(np.arange(8), {}, {})  # a real robot's data
    assert object_level_errors(no_ids, labels, train, test, np.array([0.02, 0.08])) is None


def test_a_few_training_steps_lower_the_loss_and_checkpoint(tiny_dataset, tmp_path):
    cfg = AreNetTrainConfig(dataset=DatasetRef("local/tiny", str(tiny_dataset[0])),
                            output_dir=str(tmp_path / "are"), steps=16, batch_size=3,
                            log_every=4, save_every=16, progress=False)
    result = train_are_net(cfg, AreNetConfig(device="cpu", optimizer_lr=1e-3, lr_decay=1.0))
    log = np.genfromtxt(tmp_path / "are" / "train_log.csv", delimiter=",", names=True)
    assert log["loss"][-1] < log["loss"][0]
    ckpt = tmp_path / "are" / "checkpoints" / "last"
    assert json.loads((ckpt / "config.json").read_text())["type"] == "are_net"
    loaded = AreNetPolicy.from_pretrained(str(ckpt))
    assert isinstance(loaded, AreNetPolicy) and not loaded.training
    assert np.isfinite(result["test_k_mse"])
    metrics = evaluate_are_net(ckpt, tiny_dataset[0])
    assert metrics["k_mse"] == pytest.approx(result["test_k_mse"], rel=1e-5)
    assert set(metrics) >= {"ltr_median_landing_error", "ipe_median_landing_error", "per_object"}
    # the same through cgtl-eval, which tells an ARE-Net checkpoint from a policy's
    from cgtl_lr.scripts.evaluate import main

    out = tmp_path / "are_eval.json"
    assert main([f"--policy.path={ckpt}", "--dataset.repo_id=local/tiny",
                 f"--dataset.root={tiny_dataset[0]}", "--all", f"--output={out}"]) == 0
    assert set(json.loads(out.read_text())) >= {"k_mse", "per_object"}


def test_ltr_gives_the_pead_release_speed(net):
    from cgtl_lr.physics import release_speed
    from cgtl_lr.policies.ltr import LearnedThrowReference

    ltr = LearnedThrowReference(net)
    obs = {"color": np.zeros((224, 224, 3), np.uint8), "depth": np.zeros((224, 224, 1), np.float32)}
    geometry = {"distance": 0.4, "height": -0.55, "elevation": np.pi / 4}
    ref = ltr.reference(obs, 0.05, (112, 112), geometry)
    assert ref.reason == 0 and 0 <= ref.k <= net.config.k_max
    assert ref.speed == pytest.approx(float(release_speed(0.4, -0.55, 0.05, ref.k, np.pi / 4)))
    assert ref.speed > float(release_speed(0.4, -0.55, 0.05, 0.0, np.pi / 4))  # drag needs more speed
    assert drag_coefficient(ref.speed, 0.4, -0.55, 0.05, np.pi / 4) == pytest.approx(ref.k, abs=1e-9)


def test_backbone_loads_local_weights_and_never_downloads(tmp_path, caplog):
    import logging

    import torchvision

    from cgtl_lr.policies.backbones import resnet_trunk

    reference = torchvision.models.resnet18(weights=None)
    path = tmp_path / "resnet18-imagenet.pth"
    torch.save(reference.state_dict(), path)
    with caplog.at_level(logging.INFO):
        trunk, channels = resnet_trunk("resnet18", str(path))
    assert channels == 512
    assert torch.equal(trunk[0].weight, reference.conv1.weight)
    with caplog.at_level(logging.INFO):
        resnet_trunk("resnet18", None)
    assert "random initialisation" in caplog.text and "nothing is downloaded" in caplog.text
    with pytest.raises(FileNotFoundError, match="pretrained_backbone_weights"):
        resnet_trunk("resnet18", str(tmp_path / "missing.pth"))
    with pytest.raises(ValueError, match="backbone: expected one of"):
        resnet_trunk("vgg16")


def test_frozen_inference_features_follow_the_eager_trunks_and_their_weights():
    """At inference the encoder runs a frozen graph of itself (utils/frozen.py), compiled by
    oneDNN Graph on a CPU: the eager features to float rounding, traced again after the
    weights change, and no other TorchScript left with oneDNN fusion on."""
    from cgtl_lr.policies.backbones import HeightmapEncoder

    torch.manual_seed(0)
    enc = HeightmapEncoder("resnet18", None, 0.1, 112).eval()
    color, depth = torch.rand(1, 3, 224, 224), torch.rand(1, 1, 224, 224) * 0.06
    for _ in range(2):
        with torch.no_grad():
            eager = enc.features(color, depth)
        with torch.inference_mode():
            frozen = enc(color, depth)
        assert torch.allclose(frozen, eager, atol=1e-4, rtol=1e-4)
        assert enc.__dict__["_graph"].fused  # oneDNN Graph took the trunks
        assert not torch.jit.onednn_fusion_enabled()
        with torch.no_grad():
            enc.color[0].weight.mul_(-1.0)  # a different network: the old graph would be wrong
    with torch.no_grad():
        assert not torch.allclose(enc.features(color, depth), eager, atol=1e-2)


def test_a_graph_onednn_cannot_take_runs_as_a_plain_frozen_graph(monkeypatch):
    """Where oneDNN Graph refuses a graph (it did G-Net's under bfloat16 autocast: "could not
    add op to the graph"), FrozenGraph runs `optimize_for_inference`'s graph, with the eager
    values, and leaves oneDNN fusion off."""
    from cgtl_lr.policies.cgtl.grasp_fcn import OrientedGraspFCN
    from cgtl_lr.utils import frozen
    from cgtl_lr.utils.frozen import FrozenGraph

    freeze = torch.jit.freeze

    def refusing(*args, **kwargs):  # what a refused graph does at its first run
        graph = freeze(*args, **kwargs)
        if not torch.jit.onednn_fusion_enabled():
            return graph

        def run(*inputs):
            raise RuntimeError("could not add op to the graph")
        return run

    monkeypatch.setattr(frozen.torch.jit, "freeze", refusing)
    torch.manual_seed(0)
    fcn = OrientedGraspFCN(1).eval()
    x, target = torch.rand(2, 1, 64, 64), torch.rand(2, 2)
    graph = FrozenGraph(fcn, fcn.forward)
    with torch.inference_mode():
        logits, _ = graph(x, target)
        eager, _ = fcn(x, target)
    assert not graph.fused
    assert not torch.jit.onednn_fusion_enabled()
    assert torch.allclose(logits, eager, atol=1e-4, rtol=1e-4)


def test_the_object_k_read_at_its_pixels_is_the_whole_arc_maps_mean_there():
    """LTR reads the ARC-map at the grasped object's pixels only: the mean of the whole map
    over the mask (or the grasp patch, for an empty mask), to float rounding."""
    from cgtl_lr.policies.are_net import AreNetConfig, AreNetPolicy

    torch.manual_seed(0)
    net = AreNetPolicy(AreNetConfig(backbone="resnet18", encoder_resolution=112)).eval()
    with torch.no_grad():
        for p in net.decoder.parameters():
            p.add_(0.05 * torch.randn_like(p))  # a map that varies across the object
    color, depth = torch.rand(2, 3, 224, 224), torch.rand(2, 1, 224, 224) * 0.06
    mass = torch.tensor([0.02, 0.15])
    mask = torch.zeros(2, 1, 224, 224)
    mask[0, 0, 90:130, 0:37] = 1.0  # at the image's edge too
    pixel = torch.tensor([[100.0, 100.0], [223.0, 5.0]])  # sample 1: no mask, a patch at a corner
    with torch.no_grad():
        k_u = net.image_features(color, depth)
        whole = net.object_k(net.arc_map_from_features(k_u, mass, (224, 224)), mask, pixel)
        at_pixels = net.object_k_from_features(k_u, mass, (224, 224), mask, pixel)
    assert float(whole.std()) > 0
    torch.testing.assert_close(at_pixels, whole, atol=1e-6, rtol=1e-5)


@pytest.mark.parametrize("rows, cols", [((0, 127), (0, 127)), ((0, 5), (120, 127)), ((50, 70), (3, 9)),
                                        ((127, 127), (0, 0))])
def test_the_decoder_on_a_box_gives_the_whole_maps_values_there(rows, cols):
    """`decoder_box` (LTR's k at the object) runs each transposed convolution on the inputs the
    box reads: the whole decoder's values on the box, at the map's edges too."""
    from cgtl_lr.policies.are_net import AreNetConfig, AreNetPolicy

    torch.manual_seed(0)
    net = AreNetPolicy(AreNetConfig(backbone="resnet18", encoder_resolution=112)).eval()
    with torch.no_grad():
        for p in net.decoder.parameters():
            p.add_(0.05 * torch.randn_like(p))
        fused = torch.relu(torch.randn(1, net.config.fusion_channels, 4, 4))
        whole = net.decoder(fused)[..., rows[0]:rows[1] + 1, cols[0]:cols[1] + 1]
        box = net.decoder_box(fused, rows, cols)
    assert box.shape == whole.shape
    torch.testing.assert_close(box, whole, atol=1e-6, rtol=1e-5)
    assert float(whole.std()) > 0 or whole.numel() == 1
