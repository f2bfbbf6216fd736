"""Throws that teach: the touch-down the box camera sees, the signed errors and the hindsight
speed, the throw references and speed exploration of the scripted policy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cgtl_lr.physics import release_speed
from cgtl_lr.policies.scripted import HeuristicPolicy
from cgtl_lr.rollout.hindsight import throw_labels
from cgtl_lr.sim.calibration import calibrated_k
from cgtl_lr.sim.config import DragConfig, SceneConfig
from cgtl_lr.sim.simulator import GraspThrowSimulator

from cli import assert_one_line_error, run_cli


def grasped_scene(seed: int):
    """A bin session of 8 seen objects with one of them in the hand (heuristic grasps)."""
    sim = GraspThrowSimulator(SceneConfig())
    sim.reset(seed=seed)
    policy = HeuristicPolicy(seed=seed)
    for _ in range(8):
        choice = policy.choose_grasp(sim.observe().height)
        grasp = sim.grasp(choice.pixel, choice.rotation)
        if grasp.success:
            return sim, grasp
    raise AssertionError(f"no successful heuristic grasp in bin session {seed}")


def ideal_speed(sim, target) -> float:
    geo = sim.throw_geometry(target)
    return float(release_speed(geo["distance"], geo["height"], 1.0, 0.0, geo["elevation"]))


@pytest.fixture(scope="module")
def throws():
    """Five throws of different objects and compartments, each with its grasp."""
    out = []
    for seed in range(5):
        sim, grasp = grasped_scene(100 + seed)
        target = sim.compartment_target(seed % 8)
        lever = sim.release_lever(target, grasp.held_offset)  # where the held centre will leave
        out.append((sim, grasp, sim.throw(target, 1.1 * ideal_speed(sim, target), seed % 8), lever))
    return out


def test_touchdown_is_where_the_object_first_touched_the_box(throws):
    errors = []
    for sim, grasp, throw, _ in throws:
        assert throw.touchdown.detected, throw.truth["object_name"]
        true = np.asarray(throw.truth["com_at_first_contact"])
        errors.append(np.linalg.norm(throw.touchdown.position - true))
        # the resting place is another point: objects bounce and slide after they land
        assert throw.touchdown.frames < 25  # a burst of frames, not a video
    assert np.median(errors) < 0.015, errors
    assert sum(e < 0.03 for e in errors) >= 4, errors  # a glancing wall hit can be seen late


def test_touchdown_labels_match_the_true_first_contact(throws):
    close = 0
    for sim, grasp, throw, lever in throws:
        points = np.stack([throw.touchdown.position, throw.truth["com_at_first_contact"],
                           throw.truth["rest_position"]])
        labels = throw_labels(throw.executed_speed, throw.release_position,
                              np.deg2rad(sim.config.throw.elevation_deg), grasp.mass, points, throw.target,
                              **lever)
        # (at the cell's 31-degree release the descent is flatter than at 45, so a millimetre of
        # touch-down error moves k-bar more: a steel rod's 6.7 mm gives 0.012 N s/m)
        close += int(abs(labels.k_bar[0] - labels.k_bar[1]) < 0.015
                     and abs(labels.lateral_error[0] - labels.lateral_error[1]) < 0.01)
    assert close >= 4


def test_signed_errors_on_a_hand_made_throw():
    """A drag-free flight through a point 5 cm beyond the target and 2 cm to its left."""
    release, target = np.array([0.0, 0.3, 0.25]), np.array([0.0, 0.8, -0.3])
    d, h, angle, v = 0.5, -0.55, np.deg2rad(45.0), 0.0
    v = float(release_speed(d + 0.05, h, 0.05, 0.0, angle))  # lands 5 cm beyond, at the floor
    touchdown = np.array([-0.02, 0.3 + d + 0.05, -0.3])
    labels = throw_labels(v, release, angle, 0.05, touchdown, target)
    assert labels.range_error == pytest.approx(0.05, abs=1e-3)
    assert labels.lateral_error == pytest.approx(0.02, abs=1e-9)  # -x is left, looking along +y
    # no drag explains a throw beyond the drag-free parabola: k = 0 for the hindsight speed
    assert labels.k_effective == pytest.approx(0.0, abs=1e-4)
    assert labels.hindsight_speed == pytest.approx(release_speed(d, h, 0.05, 0.0, angle), rel=1e-3)
    short = throw_labels(v, release, angle, 0.05, touchdown - [0, 0.15, 0], target)
    assert short.range_error < -0.05 and short.k_bar > 0.0 and short.hindsight_speed > v


def test_the_hindsight_speed_lands_a_replayed_throw_in_the_target():
    landed = 0
    for seed in (101, 102, 103, 104):
        sim, grasp = grasped_scene(seed)
        compartment = 5
        target = sim.compartment_target(compartment)
        snapshot = sim.snapshot()
        lever = sim.release_lever(target, grasp.held_offset)  # where the held centre will leave
        angle = np.deg2rad(sim.config.throw.elevation_deg)
        first = sim.throw(target, 0.95 * ideal_speed(sim, target), compartment)  # short: drag
        labels = throw_labels(first.executed_speed, first.release_position, angle, grasp.mass,
                              first.touchdown.position, target, **lever)
        if not np.isfinite(labels.hindsight_speed):  # no touch-down seen: nothing to replay
            continue
        assert labels.range_error < -0.02, (seed, labels.range_error)
        assert labels.hindsight_speed > first.executed_speed
        sim.restore(snapshot)
        again = sim.throw(target, float(labels.hindsight_speed), compartment)
        landed += int(again.truth["rest_compartment"] == compartment)
        replayed = throw_labels(again.executed_speed, again.release_position, angle, grasp.mass,
                                again.touchdown.position, target, **lever)
        assert abs(replayed.range_error) < 0.03, (seed, replayed.range_error)
    assert landed >= 2


def test_a_restored_snapshot_replays_the_same_throw():
    sim, grasp = grasped_scene(104)
    target = sim.compartment_target(2)
    snapshot = sim.snapshot()
    one = sim.throw(target, ideal_speed(sim, target), 2)
    sim.restore(snapshot)
    two = sim.throw(target, ideal_speed(sim, target), 2)
    np.testing.assert_array_equal(one.truth["rest_position"], two.truth["rest_position"])
    np.testing.assert_array_equal(one.touchdown.position, two.touchdown.position)


def test_heuristic_references_and_speed_noise(seen_objects):
    geometry = {"distance": 0.55, "height": -0.55, "elevation": np.deg2rad(45.0)}
    obs = {"mass": np.array([0.17]), "sim.calibrated_k": calibrated_k(seen_objects["steel_block"])}
    ideal = HeuristicPolicy(seed=0).choose_throw(obs, None, geometry)
    true_k = HeuristicPolicy(seed=0, throw_reference="true_k").choose_throw(obs, None, geometry)
    assert ideal.compensation_speed == 0.0 and true_k.reference_speed > ideal.reference_speed + 0.05
    noisy = HeuristicPolicy(seed=0, speed_noise=0.4)
    decisions = [noisy.choose_throw(obs, None, geometry) for _ in range(200)]
    v_c = np.array([d.compensation_speed for d in decisions])
    assert v_c.min() >= -0.4 and v_c.max() <= 0.4 and v_c.min() < -0.3 and v_c.max() > 0.3
    assert all(math.isclose(d.speed, d.reference_speed + d.compensation_speed) for d in decisions)
    with pytest.raises(ValueError, match="true_k needs the simulator"):
        HeuristicPolicy(throw_reference="true_k").choose_throw({"mass": [0.1]}, None, geometry)


def test_calibrated_k_is_close_to_the_objects_linear_drag(seen_objects):
    for obj in seen_objects.values():
        k = calibrated_k(obj)
        assert obj.aero.k_linear < k < obj.aero.k_linear + 3 * obj.aero.k_quadratic, obj.name
    assert calibrated_k(seen_objects["foam_ball"], SceneConfig(drag=DragConfig(enabled=False))) == 0.0


@pytest.mark.parametrize("flag, words", [
    ("--policy.speed_noise=2", ["policy.speed_noise", "[0, 1]", "got 2.0"]),
    ("--policy.speed_noise=-0.1", ["policy.speed_noise", "[0, 1]"]),
    ("--policy.throw_reference=drag", ["policy.throw_reference", "'ideal', 'ltr', 'true_k'", "'drag'"]),
    ("--policy.throw_reference=ltr", ["policy.are_net_path", "ltr needs an ARE-Net checkpoint"]),
])
def test_bad_throw_flags_give_one_line_naming_the_flag(tmp_path, flag, words):
    for command, extra in (("cgtl-record", [f"--dataset.root={tmp_path / 'd'}"]),
                           ("cgtl-eval", [f"--output_dir={tmp_path / 'e'}"])):
        out = run_cli(command, "--policy.type=heuristic", flag, *extra)
        assert_one_line_error(out, command, *words)


def test_a_missing_are_net_checkpoint_names_the_flag(tmp_path):
    out = run_cli("cgtl-eval", "--policy.type=heuristic", "--policy.throw_reference=ltr",
                  f"--policy.are_net_path={tmp_path / 'nothing'}", f"--output_dir={tmp_path / 'e'}")
    assert_one_line_error(out, "cgtl-eval", "policy.are_net_path", "config.json")


def hand_made_throw(speed: float, touchdown, lateral: float = 0.0):
    """A throw from (0, 0, 0) at 45 degrees toward +y, target 0.69928 m away, 0.5 m below."""
    from cgtl_lr.rollout.attempt import Attempt, GraspDecision, GraspOutcome, ThrowDecision, ThrowOutcome

    nan3 = np.full(3, np.nan)
    target = np.array([0.0, 0.69928, -0.5])
    outcome = ThrowOutcome(speed, False, True, np.zeros(2), nan3, False, 0.1, -1, np.zeros(3), 0.69928,
                           -0.5, np.pi / 2, np.zeros((64, 6)), touchdown_detected=True,
                           touchdown_position=np.array([-lateral, touchdown, -0.5]))
    return Attempt(color=None, depth=None, target=target, target_compartment=0, release_angle=np.pi / 4,
                   grasp=GraspDecision((10, 10), 0),
                   grasp_outcome=GraspOutcome(True, 0.05, np.zeros(6), np.zeros(6), None, nan3, 0.0),
                   throw=ThrowDecision(speed, speed), throw_outcome=outcome)


def test_counterfactual_targets_on_a_hand_computed_throw():
    """Drag-free (k-bar 0): thrown at 2.0 m/s it lands on the target (x = v cos a (v sin a +
    sqrt(v^2 sin^2 a + 2 g 0.5)) / g = 0.69928 m, g = 9.81); at 2.1 m/s it would land at 0.74945 m, 5.02 cm
    long, so r_t = exp(-0.05017 / 0.05) = 0.3666; with 3 cm of lateral error both fall."""
    from cgtl_lr.datasets.rewards import RewardConfig
    from cgtl_lr.learning.counterfactual import counterfactual_rewards

    r = counterfactual_rewards(hand_made_throw(2.0, 0.69928), [2.0, 2.1], RewardConfig())
    assert r == pytest.approx([1.0, 0.3666], abs=2e-3)
    r = counterfactual_rewards(hand_made_throw(2.0, 0.69928, lateral=0.03), [2.0, 2.1], RewardConfig())
    assert r == pytest.approx([np.exp(-0.6), np.exp(-np.hypot(0.05017, 0.03) / 0.05)], abs=2e-3)
    # a throw whose touch-down was not seen teaches nothing
    blind = hand_made_throw(2.0, np.nan)
    assert counterfactual_rewards(blind, [2.0], RewardConfig()) is None


def test_every_recorded_throw_supervises_every_compensation():
    """The throw loss pulls all K channels at the grasp pixel toward their counterfactual targets."""
    import torch

    from cgtl_lr.learning.double_dqn import DoubleDQN, DoubleDQNConfig
    from cgtl_lr.learning.replay import AgentBuffers
    from cgtl_lr.policies.cgtl import METHOD_CONFIGS
    from cgtl_lr.policies.cgtl.modeling_cgtl import POLICY_CLASSES

    torch.manual_seed(0)
    cfg = METHOD_CONFIGS["cgtl_minus"](encoder_resolution=64, are_encoder_resolution=64, fusion_channels=32)
    policy = POLICY_CLASSES["cgtl_minus"](cfg)
    k = cfg.compensation_bins
    buffers = AgentBuffers(1, 224, 0, "cpu", throw_channels=k)
    attempt = hand_made_throw(2.0, 0.69928)
    rng = np.random.default_rng(0)
    attempt.color = rng.integers(0, 255, (224, 224, 3), dtype=np.uint8)
    attempt.depth = np.zeros((224, 224), np.float32)
    attempt.grasp_outcome.mask = np.zeros((224, 224), np.uint8)
    targets = np.linspace(0.0, 1.0, k).astype(np.float32)
    buffers.add_attempt(attempt, cfg.reward, compensation=-1, counterfactual=targets)
    assert len(buffers.throw) == 1 and int(buffers.throw.action[0, 2]) == k - 1  # the best channel
    algo = DoubleDQN(policy, DoubleDQNConfig(cql_alpha=0.5))
    batch = buffers.throw.batch(np.array([0]))
    first = algo.throw_loss(batch)[0].item()
    optimizer = torch.optim.Adam(policy.mtc.parameters(), lr=1e-3)
    for _ in range(60):
        loss, info = algo.throw_loss(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert info["throw_counterfactual_share"] == 1.0 and "throw_cql_gap" not in info
    assert loss.item() < 0.2 * first
    with torch.no_grad():
        q = algo.throw_q(policy.mtc, batch["state"])[0, :, 10, 10].numpy()
    assert np.corrcoef(q, targets)[0, 1] > 0.9  # ranked as the targets, not only the executed one


def test_a_recorded_throw_read_back_for_training_has_its_counterfactual_targets(tiny_dataset):
    """The trainer reads the columns a throw's counterfactual targets come from (release point,
    touch-down): every throw of a recording whose touch-down was seen supervises all channels
    (a column missing from FRAME_COLUMNS once left every offline throw with one target)."""
    from cgtl_lr.datasets import schema as S
    from cgtl_lr.datasets.loading import load_attempts
    from cgtl_lr.datasets.rewards import RewardConfig
    from cgtl_lr.learning.cgtl_training import FRAME_COLUMNS
    from cgtl_lr.learning.counterfactual import counterfactual_rewards
    from cgtl_lr.recorders.frames import frame_to_attempt

    root, _ = tiny_dataset
    loaded = load_attempts(root, FRAME_COLUMNS, videos=[S.COLOR, S.DEPTH], images=[S.GRASP_MASK])
    attempts = [frame_to_attempt(loaded.frame(r)) for r in range(len(loaded))]
    seen = [a for a in attempts if a.thrown and a.throw_outcome.touchdown_detected]
    assert seen, "the tiny recording has no throw with a touch-down"
    for a in seen:
        r = counterfactual_rewards(a, a.throw_outcome.executed_speed + np.array([-0.1, 0.0, 0.1]), RewardConfig())
        assert r is not None and np.isfinite(r).all()


def small_policy(method="cgtl", **overrides):
    from cgtl_lr.policies.cgtl import METHOD_CONFIGS
    from cgtl_lr.policies.cgtl.modeling_cgtl import POLICY_CLASSES

    cfg = METHOD_CONFIGS[method](encoder_resolution=64, are_encoder_resolution=64, fusion_channels=32, **overrides)
    return POLICY_CLASSES[method](cfg).eval()


def test_a_recorded_throws_grasp_reward_is_what_the_methods_reference_would_have_earned():
    """r_t in a recorded throw's r_g (`RewardConfig.hindsight_throw`): the recorder threw at
    2.1 m/s and, drag-free, the object landed 5 cm long (measured r_t 0.37); the method's own
    reference, the ideal projectile's 2.0 m/s, would have put it on the target (r_t 1), so
    r_g = r_0 + w * 1. With hindsight_throw=false, and for a method without r_t in r_g, the
    measured r_t stays."""
    from cgtl_lr.datasets.rewards import RewardConfig
    from cgtl_lr.learning.cgtl_training import method_throw
    from cgtl_lr.learning.replay import AgentBuffers

    attempt = hand_made_throw(2.1, 0.74945)
    rng = np.random.default_rng(0)
    attempt.color = rng.integers(0, 255, (224, 224, 3), dtype=np.uint8)
    attempt.depth = np.zeros((224, 224), np.float32)
    attempt.grasp_outcome.mask = np.zeros((224, 224), np.uint8)
    attempt.throw_outcome.landing_error = 0.05017
    measured = float(np.exp(-0.05017 / 0.05))
    for hindsight, throw_weight, want in ((True, 1.0, 2.0), (True, 0.5, 1.5), (False, 1.0, 1.0 + measured)):
        reward = RewardConfig(throw_weight=throw_weight, hindsight_throw=hindsight)
        policy = small_policy("cgtl", reference="ipe", reward=reward)
        throw = method_throw(policy, attempt)
        assert np.isnan(throw.reference_reward) != hindsight
        buffers = AgentBuffers(1, 224, 0, "cpu", throw_channels=policy.config.compensation_bins)
        buffers.add_attempt(attempt, reward, compensation=throw.channel, counterfactual=throw.counterfactual,
                            object_k=throw.object_k, throw_reward=throw.reference_reward)
        assert float(buffers.grasp.reward[0]) == pytest.approx(want, abs=3e-3), (hindsight, throw_weight)
        assert float(buffers.throw.reward[0]) == pytest.approx(measured, abs=1e-4)  # the throw agent's: measured
    minus = small_policy("cgtl_minus", reference="ipe")  # r_g = r_0: nothing to look back on
    minus.config.reward.hindsight_throw = True
    assert np.isnan(method_throw(minus, attempt).reference_reward)


def test_the_offline_replay_gives_recorded_throws_their_hindsight_grasp_reward(tiny_dataset):
    """offline_buffers puts the hindsight r_t (the method's v_r, PE-AD with the throw's own
    k-bar) into every recorded throw's r_g, and the measured one where no touch-down was seen."""
    from cgtl_lr.datasets import schema as S
    from cgtl_lr.datasets.loading import load_attempts
    from cgtl_lr.datasets.rewards import RewardConfig, throw_performance
    from cgtl_lr.learning.cgtl_training import CGTLTrainConfig, frame_columns, offline_buffers
    from cgtl_lr.learning.counterfactual import counterfactual_rewards
    from cgtl_lr.recorders.frames import frame_to_attempt

    root, _ = tiny_dataset
    loaded = load_attempts(root, frame_columns(root), videos=[S.COLOR, S.DEPTH], images=[S.GRASP_MASK])
    attempts = [a for a in (frame_to_attempt(loaded.frame(r)) for r in range(len(loaded))) if a.valid]
    reward, looked_back = RewardConfig(hindsight_throw=True), 0
    policy = small_policy("cgtl", reference="ipe", reward=reward)
    buffers = offline_buffers(root, policy, CGTLTrainConfig(), "cpu")
    assert len(buffers.grasp) == len(attempts)
    for row, a in enumerate(attempts):
        r_t = throw_performance(a.landing_error, reward) if a.thrown else 0.0
        if a.thrown:
            v_r = policy.throw_reference(a.throw_observation(), a.grasp, a.throw_geometry())[0]
            alone = counterfactual_rewards(a, [v_r], reward)
            if alone is not None:
                r_t, looked_back = float(alone[0]), looked_back + 1
        want = 1.0 + r_t if a.grasp_success else 0.0
        assert float(buffers.grasp.reward[row]) == pytest.approx(want, abs=1e-5), row
    assert looked_back > 0, "the tiny recording has no throw with a touch-down"


def test_recorded_throws_carry_the_held_centres_release_and_the_reference_starts_there(tiny_dataset):
    """Every recorded throw keeps where the held object's centre left (lever_offset and
    lever_velocity, from the wrist's torque and the arm's kinematics); the methods' reference
    is PE-AD from there (held_release), and from the tool point with throw_lever false."""
    from cgtl_lr.datasets import schema as S
    from cgtl_lr.datasets.loading import load_attempts
    from cgtl_lr.learning.cgtl_training import LEVER_COLUMNS, frame_columns
    from cgtl_lr.physics import held_release, release_speed
    from cgtl_lr.recorders.frames import frame_to_attempt

    root, _ = tiny_dataset
    assert set(LEVER_COLUMNS) <= set(frame_columns(root))
    loaded = load_attempts(root, frame_columns(root), videos=[S.COLOR, S.DEPTH], images=[S.GRASP_MASK])
    thrown = [a for a in (frame_to_attempt(loaded.frame(r)) for r in range(len(loaded))) if a.valid and a.thrown]
    assert thrown
    on, off = small_policy("cgtl", reference="ipe"), small_policy("cgtl", reference="ipe", throw_lever=False)
    moved = 0
    for a in thrown:
        geo = a.throw_geometry()
        assert np.isfinite(geo["lever_offset"]).all() and np.isfinite(geo["lever_velocity"]).all()
        plain = release_speed(geo["distance"], geo["height"], 1.0, 0.0, geo["elevation"])
        d, h, e, f = held_release(geo["distance"], geo["height"], geo["elevation"], geo["lever_offset"],
                                  geo["lever_velocity"])
        assert off.throw_reference(a.throw_observation(), a.grasp, geo)[0] == pytest.approx(plain)
        assert on.throw_reference(a.throw_observation(), a.grasp, geo)[0] == pytest.approx(
            release_speed(d, h, 1.0, 0.0, e) / f)
        moved += abs(release_speed(d, h, 1.0, 0.0, e) / f - plain) > 1e-3
    assert moved > 0


def test_a_counterfactual_judged_at_the_touchdown_height_wants_the_faster_throw():
    """An object that came down 5 cm above the floor: judged where its flight crossed the
    target's height (the floor) the best speed puts that crossing on the target (2.0 m/s,
    drag-free); judged at the height it touched down, the flight must reach the target's
    distance 5 cm higher, which takes a faster throw."""
    from cgtl_lr.datasets.rewards import RewardConfig
    from cgtl_lr.learning.counterfactual import counterfactual_rewards
    from cgtl_lr.physics import landing_distance

    speed, angle = 2.05, np.pi / 4
    attempt = hand_made_throw(speed, 0.0)
    # where that throw's drag-free flight is 0.45 m below the release: its touch-down
    attempt.throw_outcome.touchdown_position = np.array([0.0, float(landing_distance(speed, angle, -0.45, 0.05, 0.0)), -0.45])
    speeds = np.round(np.arange(1.90, 2.201, 0.01), 2)
    at_floor = counterfactual_rewards(attempt, speeds, RewardConfig(counterfactual_height="target"))
    at_touchdown = counterfactual_rewards(attempt, speeds, RewardConfig())  # the default
    assert speeds[np.argmax(at_floor)] == pytest.approx(2.0)
    best = speeds[np.argmax(at_touchdown)]
    assert best > 2.01
    assert float(landing_distance(best, angle, -0.45, 0.05, 0.0)) == pytest.approx(0.69928, abs=0.01)
