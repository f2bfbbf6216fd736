"""The CGTL agents (issue 5): Double DQN targets, rewards, Q-map shapes, offline learning from a
recorded dataset, save/load, and resume equivalence."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.rewards import RewardConfig, grasp_reward, throw_performance
from cgtl_lr.learning.are_net import AreNetTrainConfig, DatasetRef
from cgtl_lr.learning.cgtl_training import CGTLTrainConfig, OnlineConfig, compensation_index, train_cgtl
from cgtl_lr.learning.double_dqn import DoubleDQN, DoubleDQNConfig, conservative_gap, double_dqn_target
from cgtl_lr.learning.replay import AttemptStore, TransitionBuffer
from cgtl_lr.policies.cgtl import METHOD_CONFIGS, POLICY_CLASSES
from cgtl_lr.sim.config import SceneConfig

SMALL = dict(encoder_resolution=64, are_encoder_resolution=64, fusion_channels=32)


def small_policy(kind: str = "cgtl", **kw):
    torch.manual_seed(0)
    return POLICY_CLASSES[kind](METHOD_CONFIGS[kind](**{**SMALL, **kw})).eval()


def observation(seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    depth = np.zeros((224, 224, 1), np.float32)
    depth[90:130, 80:140] = 0.03  # one object; the rest is the bin floor
    mask = depth[..., 0] > 0
    return {"color": rng.integers(0, 256, (224, 224, 3), dtype=np.uint8), "depth": depth,
            "target": np.array([0.06, 0.64, -0.30]), "mass": np.array([0.05]), "grasp_mask": mask}


# ----------------------------------------------------------------------------- Double DQN
def test_double_dqn_target_online_picks_target_values():
    q_online_next = torch.tensor([[1.0, 5.0, 3.0], [2.0, 0.0, 4.0], [9.0, float("-inf"), 0.0]])
    q_target_next = torch.tensor([[10.0, 20.0, 30.0], [40.0, 50.0, 60.0], [7.0, 99.0, 8.0]])
    reward = torch.tensor([1.0, 0.5, 0.0])
    done = torch.tensor([0.0, 1.0, 0.0])
    y = double_dqn_target(reward, done, 0.5, q_online_next, q_target_next)
    # row 0: online argmax is action 1 -> target's 20 (not the target's own max, 30)
    # row 1: done -> the reward alone; row 2: the masked (-inf) action is never picked
    assert y.tolist() == pytest.approx([1.0 + 0.5 * 20.0, 0.5, 0.5 * 7.0])


def one_transition_batch(reward: float) -> dict:
    """A batch of one grasp transition (rotation 3 at pixel (100, 100)) from one observation to
    the next, same scene; not terminal."""
    store = AttemptStore(2)
    obs = observation()
    for _ in range(2):
        store.add(obs["color"], obs["depth"], obs["target"], 0.05, obs["grasp_mask"])
    buf = TransitionBuffer(store, 2)
    buf.add(0, (100, 100, 3), reward, 1, False)
    return buf.batch(np.array([0]))


def test_grasp_loss_uses_the_target_network_for_values():
    """With gamma > 0 (the paper's G-Net and Huber targets), y bootstraps from the target net."""
    policy = small_policy("g_ipe", backbone="resnet18")
    algo = DoubleDQN(policy, DoubleDQNConfig(gamma_grasp=1.0, batch_size=2))
    batch = one_transition_batch(reward=0.0)
    with torch.no_grad():
        for p in algo.target_gnet.decoder.head.parameters():  # the target's last layer: a constant 7
            p.zero_()
        algo.target_gnet.decoder.head.bias.fill_(7.0)
    _, info = algo.grasp_loss(batch)
    assert info["grasp_y"] == pytest.approx(7.0)  # r = 0, gamma = 1, Q_target(s', .) = 7


def test_a_throw_update_leaves_the_frozen_networks_batch_norm_statistics_alone():
    """MTC-Net learns on G-Net's and ARE-Net's features as a decision computes them: neither
    network's running statistics move with a throw batch (they would in train mode)."""
    policy = small_policy("cgtl")
    algo = DoubleDQN(policy, DoubleDQNConfig(batch_size=1))
    store = AttemptStore(1)
    obs = observation()
    store.add(obs["color"], obs["depth"], obs["target"], 0.05, obs["grasp_mask"])
    buf = TransitionBuffer(store, 1)
    buf.add(0, (100, 100, 2), 0.5, -1, True)
    stats = lambda net: [m.running_mean.clone() for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d)]
    before_g, before_a = stats(policy.gnet), stats(policy.are_net)
    assert before_g and before_a
    policy.train()
    assert policy.gnet.training and not policy.are_net.training
    algo.update(iter([{"grasp": None, "throw": buf.batch(np.array([0]))}]))
    assert policy.gnet.training  # back in the mode it was in
    for before, after in ((before_g, stats(policy.gnet)), (before_a, stats(policy.are_net))):
        assert all(torch.equal(b, a) for b, a in zip(before, after))


def greedy_compensations_after_training(policy, throws) -> list[float]:
    """The greedy v_c of each of `throws` (mass, LTR's k, the v_c its counterfactual targets
    peak at), in one scene, after 40 throw updates on them."""
    values = np.asarray(policy.config.compensation_values())
    store = AttemptStore(len(throws))
    obs = observation()
    buf = TransitionBuffer(store, len(throws), channels=len(values))
    for i, (mass, k, peak) in enumerate(throws):
        store.add(obs["color"], obs["depth"], obs["target"], mass, obs["grasp_mask"])
        curve = np.exp(-np.abs(values - peak) / 0.05).astype(np.float32)
        buf.add(i, (110, 110, 10), float(curve[10]), -1, True, counterfactual=curve, object_k=k)
    batch = buf.batch(np.arange(len(throws)))
    algo = DoubleDQN(policy, DoubleDQNConfig(batch_size=len(throws)))
    policy.train()
    for _ in range(40):
        algo.update(iter([{"grasp": None, "throw": batch}]))
    policy.eval()
    with torch.no_grad():
        q = algo.throw_q(policy.mtc, batch["state"], batch["action"][:, :2], batch["complementary_info"]["object_k"])
    return values[q.argmax(dim=1).numpy()].tolist()


def test_mtc_net_learns_a_compensation_for_each_mass():
    """Counterfactual targets that peak at -0.1 m/s for a 15 g object and at +0.1 m/s for a
    150 g one (LTR's k unknown), the scene otherwise the same: after 40 throw updates the
    greedy compensation follows the mass."""
    nan = float("nan")
    throws = [(0.015, nan, -0.1), (0.15, nan, 0.1)] * 2
    assert greedy_compensations_after_training(small_policy("cgtl"), throws) == pytest.approx([-0.1, 0.1, -0.1, 0.1])


def test_mtc_net_tells_objects_of_one_mass_apart_by_their_drag():
    """Two 15 g objects in the same scene, one with LTR's k = 0.002 N s/m and one with 0.02,
    whose counterfactual targets peak at -0.1 and +0.1 m/s: after 40 throw updates the greedy
    compensation follows the drag. Without the drag shortcut the two are the same input."""
    policy = small_policy("cgtl")
    assert policy.mtc.drag_head is not None
    throws = [(0.015, 0.002, -0.1), (0.015, 0.02, 0.1)] * 2
    assert greedy_compensations_after_training(policy, throws) == pytest.approx([-0.1, 0.1, -0.1, 0.1])


def test_a_checkpoint_saved_without_the_drag_shortcut_acts_as_before(tmp_path):
    """The shortcut starts at zero: a policy whose saved weights lack it (trained before it
    existed, e.g. outputs/train/cgtl_r5) loads and scores every compensation as it did."""
    from safetensors.torch import load_file, save_file

    policy = small_policy("cgtl")
    with torch.no_grad():
        for name, p in policy.mtc.named_parameters():
            if not name.startswith("drag_head"):
                p.add_(0.01 * torch.randn_like(p))
    obs = observation()
    grasp = policy.choose_grasp(obs)
    before = policy.throw_values(obs, grasp)
    policy.save_pretrained(tmp_path)
    weights = tmp_path / "model.safetensors"
    save_file({k: v for k, v in load_file(weights).items() if "drag_head" not in k}, weights)
    again = type(policy).from_pretrained(str(tmp_path)).eval()
    assert np.allclose(again.throw_values(obs, grasp), before, atol=1e-5)


def test_a_checkpoint_of_the_old_grasp_width_loads_at_its_own_width(tmp_path):
    """G-Net's default width went from 32 to 16: a width-32 checkpoint (e.g.
    outputs/train/cgtl_r9) still loads at width 32 and chooses the grasp it chose."""
    policy = small_policy("g_ipe", grasp_width=32)
    assert policy.config.grasp_width != METHOD_CONFIGS["g_ipe"]().grasp_width  # (not the default)
    obs = observation()
    grasp = policy.choose_grasp(obs)
    policy.save_pretrained(tmp_path)
    again = type(policy).from_pretrained(str(tmp_path)).eval()
    assert again.gnet.feature_channels == 32
    again.reset(0)
    assert again.choose_grasp(obs) == grasp


def test_conservative_gap_is_logsumexp_over_allowed_actions_minus_the_data_action():
    q_all = torch.tensor([[0.0, 0.0, float("-inf")], [1.0, float("-inf"), float("-inf")]])
    gap = conservative_gap(q_all, torch.tensor([0.0, 1.0]))
    assert float(gap) == pytest.approx(np.log(2.0) / 2)  # row 1: log 2 - 0; row 2: 1 - 1


def test_cql_term_adds_alpha_times_the_gap_to_both_losses():
    policy = small_policy("cgtl")
    batch = one_transition_batch(reward=1.0)
    plain = DoubleDQN(policy, DoubleDQNConfig(batch_size=1, cql_alpha=0.0))
    conservative = DoubleDQN(policy, DoubleDQNConfig(batch_size=1, cql_alpha=0.5))
    conservative.target_gnet.load_state_dict(plain.target_gnet.state_dict())
    for name in ("grasp", "throw"):
        base, _ = getattr(plain, f"{name}_loss")(batch)
        loss, info = getattr(conservative, f"{name}_loss")(batch)
        assert info[f"{name}_cql_gap"] > 0  # the data action is one of many allowed ones
        assert float(loss) == pytest.approx(float(base) + 0.5 * info[f"{name}_cql_gap"], rel=1e-5)


def test_epsilon_schedule_is_linear_then_flat():
    cfg = DoubleDQNConfig(epsilon_start=0.5, epsilon_end=0.1, epsilon_decay_attempts=100)
    assert [cfg.epsilon(a) for a in (0, 50, 100, 500)] == pytest.approx([0.5, 0.3, 0.1, 0.1])


# ----------------------------------------------------------------------------- rewards
@pytest.mark.parametrize("success, error, include, expected", [
    (False, 0.0, True, 0.0),  # no grasp: nothing, whatever the throw
    (True, float("nan"), True, 1.0),  # grasped, landing not seen: r_0 only
    (True, 0.0, True, 2.0),  # on the target: r_0 + r_t with r_t = 1
    (True, 0.05, True, 1.0 + np.exp(-1.0)),  # one sigma away
    (True, 0.0, False, 1.0),  # CGTL-minus: no throw term
])
def test_grasp_reward_cases(success, error, include, expected):
    cfg = RewardConfig(include_throw=include)
    assert grasp_reward(success, throw_performance(error, cfg), cfg) == pytest.approx(expected)


def test_throw_performance_grows_as_the_landing_gets_closer():
    cfg = RewardConfig()
    r = [throw_performance(d, cfg) for d in (0.2, 0.1, 0.05, 0.01, 0.0)]
    assert r == sorted(r) and r[-1] == 1.0 and 0 < r[0] < 0.02


def test_replay_rewards_are_the_methods_reward_config():
    from cgtl_lr.learning.replay import AgentBuffers
    from cgtl_lr.rollout.attempt import Attempt, GraspDecision, GraspOutcome, ThrowDecision, ThrowOutcome

    obs = observation()
    nan3 = np.full(3, np.nan)
    attempt = Attempt(
        color=obs["color"], depth=obs["depth"][..., 0], target=obs["target"], target_compartment=0,
        release_angle=np.pi / 4, grasp=GraspDecision((100, 100), 3),
        grasp_outcome=GraspOutcome(True, 0.05, np.zeros(6), np.zeros(6), obs["grasp_mask"], nan3, 0.5),
        throw=ThrowDecision(1.2, 1.2),
        throw_outcome=ThrowOutcome(1.2, False, True, np.zeros(2), nan3, False, 0.05, -1, nan3, 0.5, -0.5,
                                   0.0, np.zeros((64, 6))),
        done=True)
    rewards = {}
    for kind, reward in (("cgtl", None), ("cgtl_minus", None), ("cgtl", RewardConfig(distance_scale=0.1))):
        cfg = METHOD_CONFIGS[kind](**SMALL, **({"reward": reward} if reward else {}))
        buffers = AgentBuffers(1, 224, 0, "cpu")
        buffers.add_attempt(attempt, cfg.reward, compensation=6)
        rewards[kind, cfg.reward.distance_scale] = (float(buffers.grasp.reward[0]), float(buffers.throw.reward[0]))
    r_t = np.exp(-1.0)  # 5 cm at sigma = 5 cm
    assert rewards["cgtl", 0.05] == pytest.approx((1.0 + r_t, r_t))
    assert rewards["cgtl_minus", 0.05] == pytest.approx((1.0, r_t))  # r_g without r_t
    assert rewards["cgtl", 0.1] == pytest.approx((1.0 + np.exp(-0.5), np.exp(-0.5)))


def test_online_replay_checkpoints_write_each_observation_once(tmp_path):
    from cgtl_lr.learning.replay import AgentBuffers

    def filled(n):
        buffers = AgentBuffers(10, 224, 0, "cpu")
        for i in range(n):
            obs = observation(i)
            buffers.store.add(obs["color"], obs["depth"], obs["target"], 0.01 * i, obs["grasp_mask"])
            buffers.grasp.add(i, (i, i, 0), 1.0, -1, True)
        return buffers

    store = tmp_path / "online_replay"
    filled(3).state(store)
    after_5 = filled(5).state(store)  # only rows 3-4 are new
    assert sorted(p.name for p in store.glob("*.npz")) == ["rows-0000000-0000003.npz", "rows-0000003-0000005.npz"]
    filled(7).state(store)  # a later session, then a crash before its checkpoint was kept
    back = AgentBuffers(10, 224, 0, "cpu")
    back.load_state(after_5, store)  # the kept checkpoint counts 5 rows
    reference = filled(5)
    assert back.store.size == 5 and len(back.grasp) == 5
    for k in ("color", "depth", "mass", "mask"):
        assert np.array_equal(getattr(back.store, k)[:5], getattr(reference.store, k)[:5]), k
    assert sorted(p.name for p in store.glob("*.npz")) == ["rows-0000000-0000003.npz", "rows-0000003-0000005.npz"]


def test_compensation_index_maps_recorded_speeds_to_bins():
    cfg = METHOD_CONFIGS["cgtl"](**SMALL)  # 21 bins over +-0.2 m/s, 0.02 apart
    assert compensation_index(cfg, 1.10, 1.00) == 15  # v_c = +0.10
    assert compensation_index(cfg, 1.00, 1.00) == 10
    assert compensation_index(cfg, 1.20, 1.00) == 20 and compensation_index(cfg, 0.80, 1.00) == 0
    assert compensation_index(cfg, 1.50, 1.00) == -1  # outside the bins: not a transition
    rpgt = METHOD_CONFIGS["rpgt"](**SMALL)  # around the ideal projectile: +-0.5 m/s, 0.05 apart
    assert compensation_index(rpgt, 1.10, 1.00) == 12 and compensation_index(rpgt, 1.50, 1.00) == 20
    none = METHOD_CONFIGS["cgtl_1"](**SMALL)  # absolute speeds 0.6 ... 2.4
    assert compensation_index(none, 0.6, 123.0) == 0


# ----------------------------------------------------------------------------- networks
@pytest.mark.parametrize("backbone", ["fcn", "resnet18"])
def test_q_map_shapes_at_the_paper_resolution(backbone):
    policy = small_policy("cgtl", backbone=backbone, encoder_resolution=224, are_encoder_resolution=224)
    color, depth, target = torch.rand(2, 3, 224, 224), torch.rand(2, 1, 224, 224) * 0.05, torch.rand(2, 2)
    with torch.no_grad():
        q_g, g_u, g_p = policy.gnet(color, depth, target)
        q_t = policy.throw_q(color, depth, target, torch.tensor([0.05, 0.1]))
    assert q_g.shape == (2, 18, 224, 224)
    if backbone == "fcn":  # the CPU G-Net: bottleneck features at a quarter of 112 px, no G_p
        assert g_u.shape == (2, policy.gnet.feature_channels, 28, 28) and g_p is None
    else:  # the paper's: a 7 x 7 map and the position encoder's G_p
        assert g_u.shape[-2:] == (7, 7) and g_p.shape == (2, 1, 7, 7)
    assert q_t.shape == (2, policy.config.compensation_bins, 224, 224)


def test_a_decoder_read_at_pixels_gives_its_full_map_there():
    from cgtl_lr.policies.cgtl.networks import AffordanceDecoder

    torch.manual_seed(0)
    decoder = AffordanceDecoder(8, 5, 224).eval()
    features = torch.randn(4, 8, 28, 28)
    pixels = torch.tensor([[0, 0], [223, 5], [117, 64], [3, 223]])  # corners and edges clamp
    with torch.no_grad():
        full, at = decoder(features), decoder(features, at=pixels)
    expected = full[torch.arange(4), :, pixels[:, 1], pixels[:, 0]]
    assert at.shape == (4, 5)
    torch.testing.assert_close(at, expected, atol=1e-5, rtol=1e-5)


def test_mtc_net_read_at_pixels_gives_its_full_map_there():
    """Read at grasp pixels, MTC-Net computes on a window of its grid around each: the same
    values as its whole map, at the map's corners and edges too."""
    policy = small_policy("cgtl", precision="fp32")
    torch.manual_seed(3)
    with torch.no_grad():
        for p in policy.mtc.parameters():
            p.add_(0.05 * torch.randn_like(p))  # not the initial weights (the mass head starts at 0)
    n = 6
    color, depth = torch.rand(n, 3, 224, 224), torch.rand(n, 1, 224, 224) * 0.06
    target, mass = torch.randn(n, 2), torch.rand(n) * 0.2
    pixels = torch.tensor([[0, 0], [223, 223], [5, 200], [112, 100], [60, 30], [217, 3]])
    with torch.no_grad():
        q_g, g_u, g_p = policy.gnet(color, depth, target)
        k_u = policy.are_net.image_features(color, depth).float()
        inputs = dict(color=color, depth=depth, target_xy=target, mass=mass, g_u=g_u, g_p=g_p, q_g=q_g, k_u=k_u)
        k_map = torch.rand(n, 224, 224) * 0.05  # the drag shortcut's k, per pixel for whole maps
        full = policy.mtc(**inputs, object_k=k_map)
        at = policy.mtc(**inputs, at=pixels, object_k=k_map[torch.arange(n), pixels[:, 1], pixels[:, 0]])
        assert policy.mtc.read_windows(pixels, g_u.shape[-1], 224, policy.mtc.FUSION_REACH) is not None  # windowed
    torch.testing.assert_close(at, full[torch.arange(n), :, pixels[:, 1], pixels[:, 0]], atol=1e-5, rtol=1e-5)
    assert float(full.std()) > 1e-3


def test_a_throw_update_reads_g_nets_windows_as_its_whole_maps_give_them():
    """A throw update computes G-Net's Q_g only at the windows MTC-Net reads (`window_maps`):
    Q_t at the grasp pixels and its gradients are those of the whole maps, at the edges too."""
    from cgtl_lr.learning.replay import ARE_FEATURES

    policy = small_policy("cgtl", precision="fp32")
    torch.manual_seed(4)
    with torch.no_grad():
        for p in list(policy.mtc.parameters()) + list(policy.gnet.parameters()):
            p.add_(0.05 * torch.randn_like(p))
    algo = DoubleDQN(policy, DoubleDQNConfig())
    n = 5
    state = {S.COLOR: torch.rand(n, 3, 224, 224), S.DEPTH: torch.rand(n, 1, 224, 224) * 0.06,
             S.TARGET: torch.randn(n, 3), S.MASS: torch.rand(n) * 0.2 + 0.01}
    with torch.no_grad():
        state[ARE_FEATURES] = policy.are_net.image_features(state[S.COLOR], state[S.DEPTH]).float()
    pixels = torch.tensor([[0, 0], [223, 223], [5, 200], [112, 100], [217, 3]])
    k = torch.full((n,), 0.02)
    windowed = algo.throw_q(policy.mtc, state, pixels, k)
    grads = torch.autograd.grad(windowed.sum(), list(policy.mtc.parameters()), allow_unused=True)
    q_g, g_u, g_p = algo.grasp_outputs(state)
    whole = policy.mtc(color=state[S.COLOR], depth=state[S.DEPTH], target_xy=state[S.TARGET][:, :2],
                       mass=state[S.MASS], g_u=g_u, g_p=g_p, q_g=q_g, k_u=state[ARE_FEATURES], at=pixels,
                       object_k=k)
    expected = torch.autograd.grad(whole.sum(), list(policy.mtc.parameters()), allow_unused=True)
    torch.testing.assert_close(windowed, whole, atol=1e-5, rtol=1e-5)
    for a, b in zip(grads, expected):
        if b is not None:
            torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4)
    assert float(whole.std()) > 1e-4


def test_throw_updates_read_the_are_features_stored_once_a_state():
    from cgtl_lr.learning.replay import ARE_FEATURES, AgentBuffers

    policy = small_policy("cgtl")
    algo = DoubleDQN(policy, DoubleDQNConfig())
    buffers = AgentBuffers(3, 224, 0, "cpu")
    for seed in range(3):
        obs = observation(seed)
        buffers.store.add(obs["color"], obs["depth"], obs["target"], 0.05 * (seed + 1), obs["grasp_mask"])
        buffers.throw.add(seed, (100 + seed, 110, seed), 0.5, -1, True)
    assert ARE_FEATURES in algo.state_keys("throw")
    buffers.fill_features(algo.are_features)
    buffers.throw.state_keys = algo.state_keys("throw")
    batch = buffers.throw.batch(np.array([2, 0, 1]))
    stored = batch["state"][ARE_FEATURES]
    computed = {k: v for k, v in batch["state"].items() if k != ARE_FEATURES}
    with torch.no_grad(), policy.autocast():
        live = algo.are_features(computed[S.COLOR], computed[S.DEPTH])
        q_stored = algo.throw_q(policy.mtc, batch["state"], batch["action"][:, :2])
        q_live = algo.throw_q(policy.mtc, computed, batch["action"][:, :2])
    # bfloat16 bits: exact where the features are computed in bfloat16, else to its rounding
    torch.testing.assert_close(stored, live, rtol=1e-2, atol=1e-2 * float(live.abs().max()))
    torch.testing.assert_close(q_stored, q_live, rtol=2e-2, atol=2e-2 * float(q_live.abs().max()))
    assert float((stored[0] - stored[1]).abs().max()) > 0  # each state its own


@pytest.mark.parametrize("kind", ["cgtl", "cgtl_i"])
def test_throw_updates_from_a_frozen_g_nets_stored_windows_equal_computing_them(kind):
    """With G-Net not learning (a shared G-Net's offline phase), its outputs at each throw's
    grasp pixel are cut once a transition (`fill_grasp_windows`): the throw loss and its
    gradients are the computed ones. CGTL-I's own encoder learns: only Q_g is stored, and its
    features lie on G-Net's grid (so that windows can be cut)."""
    from cgtl_lr.learning.replay import GRASP_WINDOWS, AgentBuffers

    policy = small_policy(kind, precision="fp32")
    algo = DoubleDQN(policy, DoubleDQNConfig())
    buffers = AgentBuffers(4, 224, 0, "cpu")
    for seed in range(4):
        obs = observation(seed)
        buffers.store.add(obs["color"], obs["depth"], obs["target"], 0.05 * (seed + 1), obs["grasp_mask"])
        buffers.throw.add(seed, ((0, 223, 100, 30)[seed], (5, 220, 110, 200)[seed], seed), 0.5, -1, True)
    buffers.fill_features(algo.are_features)
    buffers.throw.state_keys = algo.state_keys("throw")
    rows = np.array([3, 0, 2, 1, 0])
    losses, grads = [], []
    for stored in (False, True):
        if stored:
            assert buffers.throw.fill_grasp_windows(algo.grasp_windows, chunk=3)
            assert buffers.throw.grasp_windows["q_g"].shape == (4, 18, 120, 120)
            assert ("g_u" in buffers.throw.grasp_windows) == (kind == "cgtl")
        batch = buffers.throw.batch(rows)
        assert (GRASP_WINDOWS in batch["complementary_info"]) == stored
        policy.mtc.zero_grad()
        loss, _ = algo.throw_loss(batch)
        loss.backward()
        losses.append(loss.detach())
        grads.append(torch.cat([p.grad.flatten() for p in policy.mtc.parameters() if p.grad is not None]))
    torch.testing.assert_close(losses[1], losses[0], rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(grads[1], grads[0], rtol=1e-4, atol=1e-6)
    assert float(grads[0].abs().max()) > 0


def test_a_buffer_that_does_not_bootstrap_leaves_next_states_out():
    from lerobot.rl.data_sources.data_mixer import OnlineOfflineMixer

    store = AttemptStore(4, 224)
    obs = observation(0)
    buffers = [TransitionBuffer(store, 4, seed) for seed in (0, 1)]
    for i in range(2):
        store.add(obs["color"], obs["depth"], obs["target"], 0.05, obs["grasp_mask"])
        for b in buffers:
            b.add(i, (10, 20, 3), 1.0, 1 - i, i == 1)
    assert set(buffers[0].sample(2)["next_state"]) >= {S.COLOR, S.DEPTH}
    for b in buffers:
        b.next_states = False
    mixed = OnlineOfflineMixer(buffers[0], buffers[1], online_ratio=0.5).sample(4)
    assert mixed["next_state"] == {} and mixed["state"][S.DEPTH].shape == (4, 1, 224, 224)
    algo = DoubleDQN(small_policy("g_ipe"), DoubleDQNConfig())
    assert algo.bootstraps("grasp") is False
    assert S.COLOR not in algo.state_keys("grasp") and S.COLOR in algo.state_keys("throw")  # depth-only fcn
    buffers[0].state_keys = algo.state_keys("grasp")
    assert set(buffers[0].sample(2)["state"]) == set(algo.state_keys("grasp"))
    assert DoubleDQN(small_policy("g_ipe"), DoubleDQNConfig(gamma_grasp=0.5, grasp_loss="huber")).bootstraps("grasp")


def test_bfloat16_decisions_follow_the_float32_ones():
    fp32, bf16 = small_policy("cgtl", precision="fp32"), small_policy("cgtl", precision="bf16")
    with torch.no_grad():
        for p in fp32.parameters():
            p.add_(0.05 * torch.randn_like(p))  # not the initial weights
    bf16.load_state_dict(fp32.state_dict())
    assert next(bf16.are_net.encoder.parameters()).dtype == torch.bfloat16  # frozen: held as computed
    obs = {**observation(2), "mass": np.array([0.2])}
    q32, q16 = fp32.grasp_map(obs), bf16.grasp_map(obs)
    assert q16.dtype == torch.float32  # Q_g leaves the network in float32 either way
    assert float((q32 - q16).abs().max()) < 0.02 * fp32.config.grasp_q_max()
    g = bf16.choose_grasp(obs)
    allowed = fp32.candidate_tiers(fp32._observe(obs)["depth"])[0]
    ranked = q32.masked_fill(~allowed, float("-inf")).flatten().sort(descending=True).values
    assert float(q32[g.rotation, g.pixel[1], g.pixel[0]]) >= float(ranked[int(0.01 * allowed.sum())])
    geometry = {"distance": 0.6, "height": -0.4, "elevation": np.pi / 4}
    t32, t16 = fp32.choose_throw(obs, g, geometry), bf16.choose_throw(obs, g, geometry)
    assert t16.reference_speed == pytest.approx(t32.reference_speed, rel=0.02)
    with pytest.raises(ValueError, match="precision"):
        METHOD_CONFIGS["cgtl"](precision="fp16")


def test_method_switches_build_the_right_networks():
    assert small_policy("g_ltr").mtc is None and small_policy("g_ltr").are_net is not None
    assert small_policy("g_ipe").are_net is None
    assert hasattr(small_policy("cgtl_i").mtc, "image_encoder")
    assert not hasattr(small_policy("cgtl").mtc, "image_encoder")
    assert not hasattr(small_policy("cgtl_minus").mtc, "affordance_encoder")
    rpgt = METHOD_CONFIGS["rpgt"]()
    assert rpgt.reference == "ipe" and not rpgt.grasp_learning_online and not rpgt.mtc_uses_mass


def test_decisions_stay_on_objects_and_compose_the_throw_speed():
    policy = small_policy("cgtl")
    obs = {**observation(), "mass": np.array([0.2])}  # k / m small enough for a drag solution
    grasp = policy.choose_grasp(obs)
    u, v = grasp.pixel
    assert obs["depth"][v, u, 0] > 0 and 0 <= grasp.rotation < 18
    throw = policy.choose_throw(obs, grasp, {"distance": 0.6, "height": -0.4, "elevation": np.pi / 4})
    assert throw.speed == pytest.approx(throw.reference_speed + throw.compensation_speed)
    assert np.isclose(policy.config.compensation_values(), throw.compensation_speed).any()
    ipe = small_policy("g_ipe").choose_throw(obs, grasp, {"distance": 0.6, "height": -0.4, "elevation": np.pi / 4})
    assert throw.reference_speed > ipe.speed  # drag needs a faster throw than the ideal projectile


def test_ltr_can_aim_at_the_height_of_the_held_objects_centre():
    from cgtl_lr.policies.ltr import lying_centre_height

    obs = {**observation(), "mass": np.array([0.2])}
    assert lying_centre_height(obs["depth"], obs["grasp_mask"]) == pytest.approx(0.015)  # a 3 cm block
    on_a_pile = obs["depth"].copy()
    on_a_pile[80:140, 70:150] += 0.02  # the block lies on a 2 cm layer: still 3 cm tall
    assert lying_centre_height(on_a_pile, obs["grasp_mask"]) == pytest.approx(0.015)
    assert lying_centre_height(obs["depth"], None) == 0.0
    geometry = {"distance": 0.6, "height": -0.4, "elevation": np.pi / 4}
    floor, centre = small_policy("cgtl"), small_policy("cgtl", aim_height="object_centre")
    grasp = floor.choose_grasp(obs)
    v_floor = floor.throw_reference(obs, grasp, geometry)[0]
    v_centre = centre.throw_reference(obs, grasp, geometry)[0]
    raised = floor.throw_reference(obs, grasp, {**geometry, "height": -0.4 + 0.015})[0]
    assert v_centre == pytest.approx(raised) and v_centre > v_floor  # a higher end point, a faster throw
    with pytest.raises(ValueError, match="aim_height: expected one of"):
        small_policy("cgtl", aim_height="roof")


def test_ltr_can_aim_past_the_compartments_centre():
    obs = {**observation(), "mass": np.array([0.2])}
    geometry = {"distance": 0.6, "height": -0.4, "elevation": np.pi / 4}
    centre, beyond = small_policy("cgtl"), small_policy("cgtl", aim_beyond=0.015)
    grasp = centre.choose_grasp(obs)
    v_centre = centre.throw_reference(obs, grasp, geometry)[0]
    v_beyond = beyond.throw_reference(obs, grasp, geometry)[0]
    farther = centre.throw_reference(obs, grasp, {**geometry, "distance": 0.615})[0]
    assert v_beyond == pytest.approx(farther) and v_beyond > v_centre  # 1.5 cm farther, a faster throw
    ipe, ipe_beyond = small_policy("g_ipe"), small_policy("g_ipe", aim_beyond=0.015)
    assert ipe_beyond.throw_reference(obs, grasp, geometry)[0] > ipe.throw_reference(obs, grasp, geometry)[0]
    with pytest.raises(ValueError, match="aim_beyond: expected metres in"):
        small_policy("cgtl", aim_beyond=0.2)  # past the compartment's wall


def test_a_method_without_the_throw_term_keeps_it_out_through_save_and_load(tmp_path):
    from lerobot.configs.policies import PreTrainedConfig

    policy = small_policy("g_ltr")
    policy.config.reward.distance_scale = 0.2
    policy.save_pretrained(tmp_path / "ckpt")
    loaded = PreTrainedConfig.from_pretrained(tmp_path / "ckpt")
    assert type(loaded) is METHOD_CONFIGS["g_ltr"] and loaded == policy.config
    assert not loaded.reward.include_throw and loaded.reward.distance_scale == 0.2


def test_bad_config_names_the_field():
    with pytest.raises(ValueError, match="reference"):
        METHOD_CONFIGS["cgtl"](reference="magic")
    with pytest.raises(ValueError, match="compensation_bins"):
        METHOD_CONFIGS["cgtl"](compensation_bins=1)


def test_save_and_load_round_trip(tmp_path):
    from cgtl_lr.policies.factory import load_trained_policy

    policy = small_policy("cgtl", reward=RewardConfig(throw_weight=0.5, distance_scale=0.1))
    with torch.no_grad():
        for p in policy.parameters():
            p.add_(0.01 * torch.randn_like(p))  # not the initial weights
    policy.save_pretrained(tmp_path / "ckpt")
    loaded = load_trained_policy(tmp_path / "ckpt")
    saved = json.loads((tmp_path / "ckpt" / "config.json").read_text())
    assert type(loaded) is type(policy) and saved["type"] == "cgtl"
    assert saved["reward"] == {"grasp_reward": 1.0, "throw_weight": 0.5, "distance_scale": 0.1, "include_throw": True,
                               "hindsight_throw": False, "counterfactual_height": "touchdown"}
    assert loaded.config == policy.config and type(loaded.config.reward) is RewardConfig
    for (k, a), b in zip(policy.state_dict().items(), loaded.state_dict().values()):
        assert torch.equal(a, b), k
    obs = observation(3)
    geometry = {"distance": 0.6, "height": -0.4, "elevation": np.pi / 4}
    g1, g2 = policy.choose_grasp(obs), loaded.choose_grasp(obs)
    assert (g1.pixel, g1.rotation) == (g2.pixel, g2.rotation)
    assert policy.choose_throw(obs, g1, geometry) == loaded.choose_throw(obs, g2, geometry)


# ----------------------------------------------------------------------------- training
@pytest.fixture(scope="module")
def mixed_dataset(tmp_path_factory):
    """Random grasps (some lift something, most do not) in 3 sessions of 5 attempts."""
    from cgtl_lr.recorders.config import DatasetRecordConfig, EpisodeConfig, RecordConfig
    from cgtl_lr.recorders.recorder import record
    from cgtl_lr.recorders.config import RecordPolicyConfig as PolicyConfig

    root = tmp_path_factory.mktemp("mixed") / "mixed"
    cfg = RecordConfig(dataset=DatasetRecordConfig(repo_id="local/mixed", root=str(root), num_episodes=3),
                       episode=EpisodeConfig(max_attempts=5), scene=SceneConfig(num_objects=4),
                       policy=PolicyConfig(type="random"), seed=3, progress=False)
    record(cfg)
    return root


def test_offline_training_ranks_successful_grasps_above_failed_ones(mixed_dataset, tmp_path):
    from cgtl_lr.datasets.loading import load_attempts
    from cgtl_lr.datasets import schema as S

    cfg = CGTLTrainConfig(dataset=DatasetRef("local/mixed", str(mixed_dataset)), output_dir=str(tmp_path / "g"),
                          algorithm=DoubleDQNConfig(batch_size=4, target_update_period=25, cql_alpha=0.0),
                          offline_steps=240, online=OnlineConfig(attempts=0), checkpoint_every=1000,
                          log_every=1, progress=False)
    policy_cfg = METHOD_CONFIGS["g_ipe"](**SMALL, lr_decay=1.0)
    result = train_cgtl(cfg, policy_cfg)
    policy = POLICY_CLASSES["g_ipe"].from_pretrained(result["checkpoint"])
    attempts = load_attempts(mixed_dataset, [S.ACTION, S.GRASP_SUCCESS, S.VALID], videos=[S.COLOR, S.DEPTH])
    valid = attempts.column(S.VALID).astype(bool).reshape(-1)
    success = attempts.column(S.GRASP_SUCCESS).astype(bool).reshape(-1)[valid]
    assert 0 < success.sum() < len(success), "the fixture needs successes and failures"
    color = torch.from_numpy(attempts.images[S.COLOR][valid]).permute(0, 3, 1, 2).float() / 255
    depth = torch.from_numpy(attempts.images[S.DEPTH][valid].astype(np.float32)).reshape(len(color), 1, 224, 224)
    target = torch.from_numpy(load_attempts(mixed_dataset, [S.TARGET]).column(S.TARGET)[valid][:, :2].astype(np.float32))
    action = attempts.column(S.ACTION)[valid]
    with torch.no_grad():
        q = policy.gnet(color, depth, target)[0]
    q_logged = q[torch.arange(len(q)), action[:, 2].astype(int), action[:, 1].astype(int), action[:, 0].astype(int)]
    q_ok, q_fail = q_logged[torch.from_numpy(success)], q_logged[torch.from_numpy(~success)]
    pairs = (q_ok[:, None] > q_fail[None, :]).float().mean()  # AUC of successes over failures
    assert float(pairs) >= 0.9, (q_ok, q_fail)
    log = np.genfromtxt(tmp_path / "g" / "train_log.csv", delimiter=",", names=True, dtype=None, encoding=None)
    # single batches of 4 are noisy: compare the first ten updates with the last forty
    assert log["grasp_loss"][-40:].mean() < 0.5 * log["grasp_loss"][:10].mean()


def _tiny_run(root, out, **kw) -> CGTLTrainConfig:
    kw.setdefault("online", OnlineConfig(attempts=3, max_attempts_per_session=2, scene=SceneConfig(num_objects=3)))
    return CGTLTrainConfig(
        dataset=DatasetRef("local/mixed", str(root)), output_dir=str(out),
        algorithm=DoubleDQNConfig(batch_size=2, target_update_period=3, epsilon_decay_attempts=4,
                                  cql_alpha=0.0),
        offline_steps=4, checkpoint_every=2, log_every=1, progress=False, seed=5,
        are_net=AreNetTrainConfig(steps=2, batch_size=2), **kw)


def test_a_run_from_a_shared_grasp_net_trains_only_the_throw_agent_offline(mixed_dataset, tmp_path):
    """grasp_from: G-Net (weights, target, optimizer) from another run of the same grasp reward;
    the offline phase then leaves it alone and trains MTC-Net; ARE-Net's features of the
    offline states come from a cache the first run wrote."""
    from safetensors.torch import load_file

    from cgtl_lr.policies.are_net import AreNetConfig, AreNetPolicy

    torch.manual_seed(1)
    AreNetPolicy(AreNetConfig(encoder_resolution=64)).save_pretrained(tmp_path / "are_net")
    are = str(tmp_path / "are_net")
    cache = tmp_path / "shared" / "are_features.npz"
    no_online = OnlineConfig(attempts=0)
    shared = train_cgtl(_tiny_run(mixed_dataset, tmp_path / "g", online=no_online),
                        METHOD_CONFIGS["g_ipe"](**SMALL, are_net_path=are))
    run = _tiny_run(mixed_dataset, tmp_path / "m", online=no_online, grasp_from=shared["checkpoint"],
                    are_features_cache=str(cache))
    result = train_cgtl(run, METHOD_CONFIGS["cgtl_minus"](**SMALL, are_net_path=are))
    assert result["offline_steps"] == 4 and cache.is_file()
    source, trained = (load_file(str(Path(r["checkpoint"]) / "model.safetensors")) for r in (shared, result))
    gnet = [k for k in source if k.startswith("gnet.")]
    assert gnet and all(torch.equal(source[k], trained[k]) for k in gnet)  # G-Net untouched offline
    fresh = POLICY_CLASSES["cgtl_minus"](METHOD_CONFIGS["cgtl_minus"](**SMALL)).state_dict()
    assert any(not torch.equal(fresh[k], trained[k]) for k in trained if k.startswith("mtc."))
    state = torch.load(Path(result["checkpoint"]) / "training_state.pt", weights_only=False)
    assert state["algorithm"]["optimizers"]["grasp"]["state"]  # Adam's moments came with it

    # The cache is read, not recomputed: the same features, the ARE-Net never called.
    from cgtl_lr.learning.shared_start import store_are_features
    from cgtl_lr.learning.replay import AgentBuffers

    class NoCalls:
        policy = POLICY_CLASSES["cgtl_minus"].from_pretrained(result["checkpoint"])

        def state_keys(self, agent):
            from cgtl_lr.learning.replay import ARE_FEATURES
            return {ARE_FEATURES}

        def are_features(self, color, depth):
            raise AssertionError("computed again")

    with np.load(cache) as saved:
        rows = len(saved["features"])
    buffers = AgentBuffers(rows + 3, 224, 0, "cpu")
    buffers.store.size = rows
    store_are_features(buffers, NoCalls(), cache=str(cache), source=str(Path(mixed_dataset).resolve()))
    with np.load(cache) as saved:
        assert np.array_equal(buffers.store.features[:rows], saved["features"])

    # A G-Net trained for another grasp reward is refused, naming the flag.
    with pytest.raises(ValueError, match="grasp_from: .* differs from this policy's in \\['reward'\\]"):
        train_cgtl(_tiny_run(mixed_dataset, tmp_path / "x", online=no_online, grasp_from=shared["checkpoint"]),
                   METHOD_CONFIGS["cgtl"](**SMALL, are_net_path=are))


def test_resume_continues_to_the_same_result(mixed_dataset, tmp_path, monkeypatch):
    from cgtl_lr.policies.are_net import AreNetConfig, AreNetPolicy

    # A (random) ARE-Net checkpoint: what resume must reproduce is the Double DQN run.
    torch.manual_seed(1)
    AreNetPolicy(AreNetConfig(encoder_resolution=64)).save_pretrained(tmp_path / "are_net")
    policy_cfg = lambda: METHOD_CONFIGS["cgtl"](**SMALL, are_net_path=str(tmp_path / "are_net"))  # noqa: E731
    whole = train_cgtl(_tiny_run(mixed_dataset, tmp_path / "whole"), policy_cfg())

    # The same run, stopped by a crash in the online phase's 2nd session, then resumed.
    calls = {"n": 0}
    original = DoubleDQN.update

    def crashing(self, batches):
        calls["n"] += 1
        if calls["n"] == 4 + 3:  # 4 offline updates, then the 3rd online attempt's update
            raise KeyboardInterrupt("simulated crash")
        return original(self, batches)

    monkeypatch.setattr(DoubleDQN, "update", crashing)
    with pytest.raises(KeyboardInterrupt):
        train_cgtl(_tiny_run(mixed_dataset, tmp_path / "split"), policy_cfg())
    monkeypatch.setattr(DoubleDQN, "update", original)
    resumed = train_cgtl(_tiny_run(mixed_dataset, tmp_path / "split", resume=True), policy_cfg())

    for key in ("offline_steps", "online_attempts", "online_sessions", "online_grasp_success"):
        assert resumed[key] == whole[key], key
    a = POLICY_CLASSES["cgtl"].from_pretrained(whole["checkpoint"]).state_dict()
    b = POLICY_CLASSES["cgtl"].from_pretrained(resumed["checkpoint"]).state_dict()
    # Same data, same decisions, same updates. The weights agree to float rounding, not bit for
    # bit (two uninterrupted runs are bitwise equal): the last update after a resume computes a
    # slightly different step from bitwise-equal weights, Adam moments, learning rate and batch;
    # Adam's division by sqrt(v) lets that move a weight whose gradients are ~0 by up to a step
    # of lr (1e-3). Seen here: at most 1.8e-4, and 4 weights in 10^5 off by more than 1e-5.
    diffs = torch.cat([(a[k].float() - b[k].float()).abs().reshape(-1) for k in a])
    assert float(diffs.max()) <= 2 * policy_cfg().optimizer_lr
    assert float((diffs > 1e-5).float().mean()) < 1e-3
    pa, pb = (POLICY_CLASSES["cgtl"].from_pretrained(r["checkpoint"]) for r in (whole, resumed))
    for seed in range(3):
        ga, gb = pa.choose_grasp(observation(seed)), pb.choose_grasp(observation(seed))
        assert (ga.pixel, ga.rotation) == (gb.pixel, gb.rotation)
    from cgtl_lr.datasets.validate import validate_dataset

    for run in ("whole", "split"):  # the online attempts are a valid dataset, none lost or doubled
        root = tmp_path / run / "online_dataset"
        assert validate_dataset(root) == []
        info = json.loads((root / "meta" / "info.json").read_text())
        assert info["total_frames"] == whole["online_attempts"]
        assert info["total_episodes"] == whole["online_sessions"]


def test_recording_with_a_trained_checkpoint(tmp_path):
    """cgtl-record --policy.path=CHECKPOINT: the trained policy grasps and throws."""
    from cgtl_lr.datasets.loading import load_attempts
    from cgtl_lr.datasets import schema as S
    from cgtl_lr.recorders.config import DatasetRecordConfig, EpisodeConfig, RecordConfig, RecordPolicyConfig
    from cgtl_lr.recorders.recorder import record

    policy = small_policy("cgtl")
    policy.save_pretrained(tmp_path / "ckpt")
    root = tmp_path / "by_cgtl"
    record(RecordConfig(dataset=DatasetRecordConfig(repo_id="local/by_cgtl", root=str(root), num_episodes=1),
                        episode=EpisodeConfig(max_attempts=3), scene=SceneConfig(num_objects=3),
                        policy=RecordPolicyConfig(type="cgtl", path=str(tmp_path / "ckpt")), seed=1,
                        progress=False))
    from cgtl_lr.datasets.validate import validate_dataset

    assert validate_dataset(root) == []
    a = load_attempts(root, [S.ACTION, S.THROWN, S.COMPENSATION_SPEED, S.REFERENCE_SPEED])
    assert len(a) >= 1
    thrown = a.column(S.THROWN).astype(bool).reshape(-1)
    v_c = a.column(S.COMPENSATION_SPEED).reshape(-1)[thrown]
    assert all(np.isclose(policy.config.compensation_values(), c).any() for c in v_c)  # MTC-Net's bins
    assert (a.column(S.ACTION)[:, 2] < policy.config.rotations).all()


def test_a_shared_gnet_is_matched_by_the_grasp_reward_it_learned():
    """A checkpoint written before a reward field existed has that field's default; where a
    counterfactual throw is judged enters r_g only with the hindsight option."""
    from cgtl_lr.datasets.rewards import RewardConfig
    from cgtl_lr.learning.shared_start import grasp_reward_settings
    from cgtl_lr.utils.jsonable import jsonable

    defaults = jsonable(RewardConfig())
    older = {k: v for k, v in defaults.items() if k != "counterfactual_height"}
    assert grasp_reward_settings(older, defaults) == grasp_reward_settings(defaults, defaults)
    at_the_floor = dict(defaults, counterfactual_height="target")
    assert grasp_reward_settings(at_the_floor, defaults) == grasp_reward_settings(older, defaults)
    hindsight = dict(defaults, hindsight_throw=True)
    assert grasp_reward_settings(dict(hindsight, counterfactual_height="target"), defaults) != \
        grasp_reward_settings(hindsight, defaults)
    assert grasp_reward_settings(dict(defaults, throw_weight=0.25), defaults) != grasp_reward_settings(defaults, defaults)
