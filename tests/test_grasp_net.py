"""The CPU G-Net (one network on rotated heightmaps), its loss, and the no-repeat rule."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cgtl_lr.learning.double_dqn import DoubleDQN, DoubleDQNConfig
from cgtl_lr.policies.cgtl import METHOD_CONFIGS, POLICY_CLASSES, RotatedGraspNet
from cgtl_lr.rollout import GraspDecision


def scene(seed: int, size: int = 224) -> np.ndarray:
    """A heightmap with a few boxes on the bin floor."""
    rng = np.random.default_rng(seed)
    depth = np.zeros((size, size), np.float32)
    for _ in range(4):
        u, v = rng.integers(30, size - 30, 2)
        w, h = rng.integers(6, 30, 2)
        depth[v - h // 2:v + h // 2, u - w // 2:u + w // 2] = rng.uniform(0.01, 0.05)
    return depth


def test_a_rotated_scene_gives_the_rotated_q_map():
    torch.manual_seed(0)
    net = RotatedGraspNet(18).eval()
    depth = scene(0)
    target = torch.tensor([[0.1, 0.7]])
    with torch.no_grad():
        q, _, _ = net(None, torch.from_numpy(depth)[None, None], target)
        turned, _, _ = net(None, torch.from_numpy(np.ascontiguousarray(np.rot90(depth)))[None, None], target)
    # The scene turned by +90 degrees (counter-clockwise from above): a grasp at (u, v) with the
    # fingers closing along phi is the grasp at (v, W - 1 - u) along phi + 90 deg, 9 rotations
    # on. Rotations 0-8 become 9-17 and the network sees the very same view: exact. (9-17 become
    # 0-8, the same grasps seen turned by 180 degrees, which the network learns by augmentation.)
    expected = torch.rot90(q[0, :9], 1, dims=(1, 2))
    assert torch.allclose(turned[0, 9:], expected, atol=1e-4), float((turned[0, 9:] - expected).abs().max())
    assert float(q.std()) > 1e-3  # the map is not flat: the comparison means something


def test_windows_of_the_q_map_are_the_whole_maps_cut_there():
    """`window_maps` turns the views back only at square windows (what MTC-Net reads at a
    throw's grasp pixel): the whole map's values there; past the map's edge, its edge."""
    torch.manual_seed(0)
    net = RotatedGraspNet(18).eval()
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.05 * torch.randn_like(p))  # (a map that is not flat)
    depth = torch.from_numpy(np.stack([scene(1), scene(2), scene(3)]))[:, None]
    target = torch.tensor([[0.1, 0.7], [-0.2, 0.6], [0.0, 0.65]])
    origin = torch.tensor([[40, 64], [-32, 150], [130, -8]])  # inside; past the left; past the top
    with torch.no_grad():
        whole, features, _ = net(None, depth, target)
        windows, window_features = net.window_maps(None, depth, target, origin, 120)
    assert windows.shape == (3, 18, 120, 120)
    steps = torch.arange(120)
    for i, (u, v) in enumerate(origin.tolist()):
        expected = whole[i][:, (v + steps).clamp(0, 223)][:, :, (u + steps).clamp(0, 223)]
        torch.testing.assert_close(windows[i], expected, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(window_features, features)
    assert float(whole.std()) > 1e-3


@pytest.mark.parametrize("size", [79, 81, 33])
def test_a_patch_scored_at_its_centre_alone_scores_as_the_whole_patch(size):
    """`centre_logits` (a decision's re-ranking) computes the full-resolution layers only where
    the centre pixel reads them: the whole forward pass's value there."""
    from cgtl_lr.policies.cgtl.grasp_fcn import OrientedGraspFCN

    torch.manual_seed(0)
    fcn = OrientedGraspFCN(1, 16)
    with torch.no_grad():
        for p in fcn.parameters():
            p.add_(0.1 * torch.randn_like(p))
        for m in fcn.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.normal_()
                m.running_var.uniform_(0.5, 2.0)
    fcn.eval()
    x, target = torch.randn(5, 1, size, size), torch.randn(5, 2)
    with torch.inference_mode():
        whole = fcn(x, target)[0][:, 0, size // 2, size // 2]
        centre = fcn.centre_logits(x, target)
    torch.testing.assert_close(centre, whole, atol=1e-5, rtol=1e-5)
    assert float(whole.std()) > 1e-2
    with pytest.raises(RuntimeError, match="eval mode"):
        fcn.train().centre_logits(x, target)


def test_several_states_turn_back_as_each_alone():
    from cgtl_lr.policies.grasp_geometry import unrotated_maps

    views = torch.randn(3 * 18, 2, 112, 112)
    together = unrotated_maps(views, 18, 224, 224)
    alone = torch.cat([unrotated_maps(views[18 * i:18 * (i + 1)], 18, 224, 224) for i in range(3)])
    assert torch.equal(together, alone)


def test_few_channel_batch_norm_in_the_contiguous_layout_is_batch_norm():
    """ConvBNReLU normalises few channels through the contiguous layout in training (a CPU's
    channels-last kernel is slow there): the same values, gradients and running statistics."""
    from cgtl_lr.policies.cgtl.grasp_fcn import ConvBNReLU

    torch.manual_seed(0)
    x = (torch.randn(6, 4, 21, 21) * 3 + 1).contiguous(memory_format=torch.channels_last).requires_grad_()
    bn, reference = torch.nn.BatchNorm2d(4), torch.nn.BatchNorm2d(4)
    out = ConvBNReLU.normalised(bn, x)
    assert out.is_contiguous(memory_format=torch.channels_last)
    expected = reference(x.detach().contiguous().requires_grad_())
    torch.testing.assert_close(out, expected)
    torch.testing.assert_close(bn.running_mean, reference.running_mean)
    torch.testing.assert_close(bn.running_var, reference.running_var)
    grad = torch.randn_like(out)
    out.backward(grad)
    leaf = x.detach().contiguous().requires_grad_()
    reference2 = torch.nn.BatchNorm2d(4)
    reference2(leaf).backward(grad.contiguous())
    torch.testing.assert_close(x.grad, leaf.grad)


@pytest.mark.parametrize("pass_bytes", [1, 3_000_000, 10 ** 12])
def test_the_views_a_few_at_a_time_give_the_map_of_one_pass(monkeypatch, pass_bytes):
    import cgtl_lr.policies.cgtl.grasp_fcn as grasp_fcn

    torch.manual_seed(0)
    net = RotatedGraspNet(18, width=32).eval()  # (a 16-channel stem: 802 kB a 112-px view)
    depth = torch.from_numpy(np.stack([scene(1), scene(2)]))[:, None]
    target = torch.tensor([[0.1, 0.7], [-0.2, 0.6]])
    with torch.no_grad():
        monkeypatch.setattr(grasp_fcn, "CPU_PASS_BYTES", 10 ** 12)
        assert net.views_per_pass(torch.zeros(36, 1, 112, 112)) == 36
        whole, features, _ = net(None, depth, target)
        monkeypatch.setattr(grasp_fcn, "CPU_PASS_BYTES", pass_bytes)
        views = net.views_per_pass(torch.zeros(36, 1, 112, 112))
        assert views == {1: 1, 3_000_000: 3, 10 ** 12: 36}[pass_bytes]
        chunked, chunked_features, _ = net(None, depth, target)
    assert torch.allclose(chunked, whole, atol=1e-6) and torch.allclose(chunked_features, features, atol=1e-6)
    with torch.enable_grad():  # with gradients (training): one pass
        assert net.views_per_pass(torch.zeros(36, 1, 112, 112)) == 36


def test_patch_q_is_the_map_q_at_the_grasp():
    """Training reads Q from a patch around each grasp: the same value the whole map has."""
    torch.manual_seed(1)
    net = RotatedGraspNet(18, use_color=True).eval()
    depth = torch.from_numpy(scene(3))[None, None]
    color = torch.rand(1, 3, 224, 224)
    target = torch.tensor([[0.0, 0.65]])
    with torch.no_grad():
        q, _, _ = net(color, depth, target)
        for u, v, r in ((112, 112, 0), (90, 140, 5), (130, 70, 13)):
            at = net.q_at(color, depth, target, torch.tensor([[u, v, r]]))
            assert float(at) == pytest.approx(float(q[0, r, v, u]), abs=0.03), (u, v, r)


@pytest.mark.parametrize("training", [True, False])
def test_a_layer_given_two_inputs_convolves_their_concatenation(training):
    from cgtl_lr.policies.cgtl.grasp_fcn import conv

    torch.manual_seed(2)
    layer = conv(12, 8).train(training)
    with torch.no_grad():
        layer[1].running_mean.uniform_(-0.5, 0.5)
        layer[1].running_var.uniform_(0.5, 2.0)
    a, b = torch.randn(3, 5, 20, 20), torch.randn(3, 7, 20, 20)
    with torch.set_grad_enabled(training):
        torch.testing.assert_close(layer(a, b), layer(torch.cat([a, b], dim=1)), atol=1e-5, rtol=1e-5)


def grasp_batch(n: int = 16):
    """n grasp transitions on box scenes: successes in the middle of a box, failures on the floor."""
    from cgtl_lr.datasets import schema as S

    depths, actions, rewards = [], [], []
    rng = np.random.default_rng(0)
    for i in range(n):
        depth = scene(100 + i)
        ys, xs = np.nonzero(depth > 0) if i % 2 == 0 else np.nonzero(depth == 0)
        j = rng.integers(len(xs))
        depths.append(depth)
        actions.append((xs[j], ys[j], rng.integers(18)))
        rewards.append(float(i % 2 == 0))
    d = torch.from_numpy(np.stack(depths))[:, None]
    state = {S.COLOR: torch.zeros(n, 3, 224, 224), S.DEPTH: d, S.TARGET: torch.zeros(n, 3)}
    return {"state": state, "next_state": state, "action": torch.tensor(actions), "reward": torch.tensor(rewards),
            "done": torch.ones(n), "truncated": torch.zeros(n)}


def test_the_grasp_loss_overfits_a_batch():
    torch.manual_seed(0)
    policy = POLICY_CLASSES["g_ipe"](METHOD_CONFIGS["g_ipe"](optimizer_lr=3e-3))
    algo = DoubleDQN(policy, DoubleDQNConfig(grasp_augment=False))
    batch = grasp_batch()
    policy.train()
    losses = [algo.update(iter([{"grasp": batch, "throw": None}])).losses["grasp_loss"] for _ in range(80)]
    assert losses[-1] < 0.1 < losses[0], losses[::10]
    policy.eval()
    with torch.no_grad():
        q = policy.gnet.q_at(None, batch["state"]["observation.images.depth"], torch.zeros(16, 2), batch["action"])
    success = batch["reward"] > 0
    assert float(q[success].min()) > float(q[~success].max())  # every success above every failure


def test_bce_refuses_a_bootstrapped_target_and_a_network_without_logits():
    policy = POLICY_CLASSES["g_ipe"](METHOD_CONFIGS["g_ipe"]())
    with pytest.raises(ValueError, match="algorithm.grasp_loss: bce"):
        DoubleDQN(policy, DoubleDQNConfig(gamma_grasp=0.5))
    DoubleDQN(policy, DoubleDQNConfig(gamma_grasp=0.5, grasp_loss="huber"))  # fine


def planted_policy(peak=(150, 60, 4)):
    """A CGTL policy whose Q_g is a fixed map with its highest value at `peak` = (u, v, rotation)
    (no network behind it, so no mirror re-ranking)."""
    policy = POLICY_CLASSES["g_ipe"](METHOD_CONFIGS["g_ipe"](grasp_smoothing_px=0.0, grasp_rerank=0)).eval()
    q = torch.full((1, 18, 224, 224), 0.2)
    u, v, r = peak
    q[0, r, v, u] = 0.9
    q[0, (r + 5) % 18, v + 20, u - 30] = 0.8  # the second best, elsewhere

    def observe(observation):
        depth = torch.from_numpy(np.asarray(observation["depth"], np.float32)[..., 0])[None, None]
        return {"q_g": q, "depth": depth}

    policy._observe = observe
    return policy


def observation(depth: np.ndarray) -> dict:
    return {"color": np.zeros((224, 224, 3), np.uint8), "depth": depth[..., None], "target": np.zeros(3)}


def test_a_failed_grasp_is_not_tried_again_in_an_unchanged_scene():
    depth = np.full((224, 224), 0.02, np.float32)
    policy = planted_policy()
    policy.reset(0)
    first = policy.choose_grasp(observation(depth))
    assert first == GraspDecision((150, 60), 4)
    second = policy.choose_grasp(observation(depth))  # no throw in between: the first failed
    assert second == GraspDecision((120, 80), 9)
    assert policy.choose_grasp(observation(depth)) not in (first, second)
    # The scene changed where the first grasp was tried: it may be tried again.
    moved = depth.copy()
    moved[40:80, 130:170] = 0.035
    assert policy.choose_grasp(observation(moved)) == first
    # A grasp that lifted something (a throw followed) is not a failure.
    policy.reset(0)
    policy.choose_grasp(observation(depth))
    policy.memory.held()
    assert policy.choose_grasp(observation(depth)) == first
    # Without the rule, greedy repeats its failure.
    greedy = planted_policy()
    greedy.config.no_repeat = False
    greedy.reset(0)
    assert greedy.choose_grasp(observation(depth)) == greedy.choose_grasp(observation(depth)) == first


def test_a_failure_nudged_by_a_few_pixels_stays_forbidden():
    """A failed grasp that pushed its object 2 px is the same grasp; a real move frees it."""
    from cgtl_lr.policies.cgtl.failure_memory import FailureMemory

    memory = FailureMemory()
    depth = np.zeros((224, 224), np.float32)
    depth[50:80, 60:75] = 0.03
    memory.tried(GraspDecision((67, 65), 4), depth)
    nudged = np.roll(depth, 2, axis=1)
    assert memory.forbidden(nudged, 18)  # still remembered
    moved = np.roll(depth, 12, axis=1)
    assert memory.forbidden(moved, 18) == []  # the object moved for real


def test_the_forbidden_neighbourhood_of_a_failure_is_the_configured_one():
    """no_repeat_radius [m] and no_repeat_rotations say what "the same grasp" is: pixels within
    the radius (1.25 mm a pixel), rotations within the steps, wrapping around."""
    depth = np.full((224, 224), 0.02, np.float32)
    for radius, steps in ((0.005, 1), (0.010, 2)):
        policy = planted_policy(peak=(150, 60, 17))
        policy.config.no_repeat_radius, policy.config.no_repeat_rotations = radius, steps
        policy.memory = type(policy.memory)(radius=round(radius / 0.00125), rotations=steps)
        policy.reset(0)
        policy.choose_grasp(observation(depth))  # tried, and no throw followed
        blocks = policy.memory.forbidden(depth, 18)
        px = round(radius / 0.00125)
        assert sorted({r for r, _, _ in blocks}) == sorted((17 + k) % 18 for k in range(-steps, steps + 1))
        _, rows, cols = blocks[0]
        assert (rows.start, rows.stop, cols.start, cols.stop) == (60 - px, 60 + px + 1, 150 - px, 150 + px + 1)


def test_the_policy_builds_its_failure_memory_from_the_config():
    policy = POLICY_CLASSES["g_ipe"](METHOD_CONFIGS["g_ipe"](no_repeat_radius=0.010, no_repeat_rotations=2))
    assert (policy.memory.radius, policy.memory.rotations) == (8, 2)


def test_the_greedy_grasp_is_the_best_peak_by_the_mean_of_its_view_and_its_mirror_image():
    """grasp_rerank: the best local peaks of the smoothed, masked Q_g (each the maximum of its
    square, best first, as a full top-k over them ranks them) are scored again by the mean of
    their Q and their mirrored patch's; 0 gives the plain argmax."""
    import math

    import torch.nn.functional as F

    torch.manual_seed(0)
    policy = POLICY_CLASSES["g_ipe"](METHOD_CONFIGS["g_ipe"](grasp_rerank=4)).eval()
    with torch.no_grad():
        for p in policy.gnet.parameters():
            p.add_(0.05 * torch.randn_like(p))  # a map with many peaks
    depth = np.zeros((224, 224), np.float32)
    depth[40:90, 50:80], depth[120:150, 100:190], depth[170:200, 30:60] = 0.03, 0.02, 0.045
    obs = observation(depth)
    with torch.inference_mode():
        out = policy._observe(obs)
        q_g = policy.smoothed(out["q_g"][0])
        q = torch.where(policy.candidate_tiers(out["depth"])[0], q_g, torch.tensor(float("-inf")))
        size = 2 * policy.config.grasp_rerank_px + 1
        peak = (q == F.max_pool2d(q[None], size, stride=1, padding=size // 2)[0]) & torch.isfinite(q)
        values, flat = torch.topk(torch.where(peak, q, torch.tensor(float("-inf"))).flatten(), 4)
        rotation, rest = flat // (224 * 224), flat % (224 * 224)
        v, u = rest // 224, rest % 224
        assert [t.tolist() for t in policy.rerank_candidates(q)] == [rotation.tolist(), v.tolist(), u.tolist()]
        with policy.autocast():
            mirrored = policy.gnet.patch_logits(out["color"].expand(4, -1, -1, -1), out["depth"].expand(4, -1, -1, -1),
                                                out["target"].expand(4, -1), torch.stack([u, v], 1),
                                                rotation.float() * (math.pi / 18), mirror=torch.ones(4, dtype=torch.bool))
        j = int(torch.argmax(values + policy.gnet.q_max * torch.sigmoid(mirrored)))
    assert j != 0  # (this map: the mirror image changes the choice)
    policy.reset(0)
    assert policy.choose_grasp(obs) == GraspDecision((int(u[j]), int(v[j])), int(rotation[j]))
    policy.config.grasp_rerank = 0
    policy.reset(0)
    assert policy.choose_grasp(obs) == GraspDecision((int(u[0]), int(v[0])), int(rotation[0]))


def test_four_views_score_each_peak_by_its_mirror_and_both_half_turns_too():
    """grasp_rerank_views: 4 scores each peak by the mean of its map value and three patches
    (mirrored; half-turned, the same grasp for a two-finger gripper; half-turned and mirrored),
    the views G-Net's augmentation trains on; 2 (the default) by the map value and the mirror."""
    import math

    torch.manual_seed(1)
    policy = POLICY_CLASSES["g_ipe"](METHOD_CONFIGS["g_ipe"](grasp_rerank=6, grasp_rerank_views=4)).eval()
    with torch.no_grad():
        for p in policy.gnet.parameters():
            p.add_(0.05 * torch.randn_like(p))
    depth = np.zeros((224, 224), np.float32)
    depth[40:90, 50:80], depth[120:150, 100:190], depth[170:200, 30:60] = 0.03, 0.02, 0.045
    obs = observation(depth)
    with torch.inference_mode():
        out = policy._observe(obs)
        q = torch.where(policy.candidate_tiers(out["depth"])[0], policy.smoothed(out["q_g"][0]),
                        torch.tensor(float("-inf")))
        rotation, v, u = policy.rerank_candidates(q)
        k, angle = len(rotation), rotation.float() * (math.pi / 18)

        def view(turn: float, mirror: bool) -> torch.Tensor:
            with policy.autocast():
                logits = policy.gnet.patch_logits(
                    out["color"].expand(k, -1, -1, -1), out["depth"].expand(k, -1, -1, -1),
                    out["target"].expand(k, -1), torch.stack([u, v], 1), angle + turn,
                    mirror=torch.full((k,), mirror, dtype=torch.bool))
            return policy.gnet.q_max * torch.sigmoid(logits.float())

        two = q[rotation, v, u] + view(0.0, True)
        four = two + view(math.pi, False) + view(math.pi, True)
    best = {n: int(torch.argmax(s)) for n, s in (("two", two), ("four", four))}
    assert best["two"] != best["four"]  # (this map: the half-turned views change the choice)
    for views, j in ((4, best["four"]), (2, best["two"])):
        policy.config.grasp_rerank_views = views
        policy.reset(0)
        assert policy.choose_grasp(obs) == GraspDecision((int(u[j]), int(v[j])), int(rotation[j]))
    with pytest.raises(ValueError, match="grasp_rerank_views: expected one of \\[2, 4\\], got 3"):
        METHOD_CONFIGS["cgtl"](grasp_rerank_views=3)


def test_when_every_clear_grasp_failed_the_next_one_comes_from_the_other_object_pixels():
    """A knob in a corner may have a handful of clear grasps, all failing: the agent then ranks
    every other pixel of the contents rather than retrying its best failure."""
    depth = np.zeros((224, 224), np.float32)
    depth[100:120, 100:120] = 0.03
    policy = planted_policy(peak=(110, 110, 4))
    tiers = policy.candidate_tiers(torch.from_numpy(depth)[None, None])
    assert [int(t.sum()) for t in tiers] == sorted(int(t.sum()) for t in tiers)  # narrowest first
    only = torch.zeros_like(tiers[0])
    only[4, 110, 110] = True  # one clear grasp, the best
    policy.candidate_tiers = lambda d: [only, tiers[-2], tiers[-1]]
    policy.reset(0)
    first = policy.choose_grasp(observation(depth))
    assert first == GraspDecision((110, 110), 4)
    second = policy.choose_grasp(observation(depth))  # the first failed
    assert second != first
    assert depth[second.pixel[1], second.pixel[0]] > 0  # still on the object


@pytest.mark.slow
def test_a_short_training_run_grasps_better_than_random_object_pixels(tmp_path):
    """A few minutes of offline learning on an exploring recording: in fresh bins the greedy
    grasp lifts an object more often than a random pixel of an object with a random rotation,
    and the unmasked argmax of Q_g lies on an object far more often than a random pixel."""
    from cgtl_lr.learning.are_net import DatasetRef
    from cgtl_lr.learning.cgtl_training import CGTLTrainConfig, OnlineConfig, train_cgtl
    from cgtl_lr.policies.factory import PolicyChoice, load_trained_policy
    from cgtl_lr.recorders.config import DatasetRecordConfig, EpisodeConfig, RecordConfig
    from cgtl_lr.recorders.recorder import record
    from cgtl_lr.sim.config import SceneConfig
    from cgtl_lr.sim.env import GraspThrowEnv

    root = tmp_path / "explore"
    record(RecordConfig(dataset=DatasetRecordConfig(repo_id="local/explore", root=str(root), num_episodes=4),
                        episode=EpisodeConfig(max_attempts=10), scene=SceneConfig(num_objects=6),
                        policy=PolicyChoice(explore_random=0.25, explore_rotation=0.3), seed=2, progress=False))
    cfg = CGTLTrainConfig(dataset=DatasetRef("local/explore", str(root)), output_dir=str(tmp_path / "g"),
                          # 250, not 150, since the cell throws at 31 degrees: its recording's bins
                          # differ, and at 150 the argmax lay on an object in 5 of the 12 (CI, xdist)
                          offline_steps=250, online=OnlineConfig(attempts=0), checkpoint_every=1000,
                          log_every=50, progress=False)
    train_cgtl(cfg, METHOD_CONFIGS["g_ipe"]())
    policy = load_trained_policy(tmp_path / "g" / "checkpoints" / "last")
    sim = GraspThrowEnv(SceneConfig(num_objects=6), max_attempts=5)
    rng = np.random.default_rng(0)
    greedy, random_pixel, on_object, share = [], [], [], []
    for seed in range(12):
        obs, _ = sim.reset(seed=500 + seed)
        seg = sim.unwrapped.sim.observe(with_segmentation=True).segmentation.copy()
        share.append(float((seg >= 0).mean()))
        q = policy.grasp_map(obs)
        _, rest = divmod(int(torch.argmax(q)), q.shape[1] * q.shape[2])
        v, u = divmod(rest, q.shape[2])
        on_object.append(bool(seg[v, u] >= 0))
        policy.reset(seed)
        g = policy.choose_grasp(obs)
        greedy.append(sim.unwrapped.sim.grasp(g.pixel, g.rotation).success)
        sim.reset(seed=500 + seed)  # the same bin again
        vs, us = np.nonzero(seg >= 0)
        i = int(rng.integers(len(vs)))
        random_pixel.append(sim.unwrapped.sim.grasp((int(us[i]), int(vs[i])), int(rng.integers(18))).success)
    sim.close()
    assert np.mean(greedy) >= np.mean(random_pixel) + 0.2, (greedy, random_pixel)
    assert np.mean(on_object) >= 0.5 > 2 * np.mean(share), (on_object, np.mean(share))


def test_boolean_views_turned_back_by_a_gather_are_the_nearest_sampling():
    from cgtl_lr.policies.grasp_geometry import unrotated_maps, unrotated_masks

    torch.manual_seed(0)
    for b in (1, 2):
        views = torch.rand(b * 18, 1, 112, 112) > 0.5
        expected = unrotated_maps(views.float(), 18, 224, 224, mode="nearest") > 0.5
        assert torch.equal(unrotated_masks(views, 18, 224, 224), expected)
