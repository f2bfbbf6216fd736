"""The Gymnasium environment: registration, spaces, determinism, bad input, invalid attempts."""

import gymnasium as gym
import numpy as np
import pytest

from cgtl_lr.policies.scripted import HeuristicPolicy
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.simulator import InvalidAction, SimulationUnstable


def make(num_objects=3, max_attempts=4, **kw):
    return gym.make("cgtl_lr/GraspThrow-v0", scene=SceneConfig(num_objects=num_objects),
                    max_attempts=max_attempts, **kw)


def rollout(seed, attempts=3):
    env = make()
    obs, info = env.reset(seed=seed)
    policy = HeuristicPolicy(seed=seed)
    log = [obs["depth"].copy(), info["objects"]]
    for _ in range(2 * attempts):
        action = policy.act(obs, env.unwrapped.throw_geometry())
        obs, reward, terminated, truncated, info = env.step(action)
        log.append((info["phase"], reward, info.get("mass"), info.get("landing_error")))
        if terminated or truncated:
            break
    env.close()
    return log


def test_registered_with_declared_spaces():
    env = make()
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["color"].shape == (224, 224, 3) and obs["depth"].shape == (224, 224, 1)
    assert obs["phase"] == 0 and obs["mass"][0] == 0.0
    assert set(env.action_space.spaces) == {"grasp_pixel", "rotation", "speed"}
    assert env.action_space["rotation"].n == 18
    assert len(info["objects"]) == 3
    env.close()


def test_attempt_is_grasp_then_throw_with_measured_mass_and_truth():
    env = make(num_objects=2, max_attempts=6)
    obs, _ = env.reset(seed=11)
    policy = HeuristicPolicy(seed=11)
    saw_throw = False
    for _ in range(12):
        action = policy.act(obs, env.unwrapped.throw_geometry())
        obs, reward, terminated, truncated, info = env.step(action)
        if info["phase"] == 0 and info["grasp_success"]:
            assert obs["phase"] == 1
            assert obs["mass"][0] == pytest.approx(info["truth"]["true_mass"], abs=0.003)
            assert np.linalg.norm(obs["wrench"]) > 5  # the gripper's weight at least
        if info["phase"] == 1:
            saw_throw = True
            assert reward == float(info["throw_success"])
            truth = info["truth"]
            assert {"object_name", "rest_position", "rest_compartment", "first_contact"} <= set(truth)
            assert obs["phase"] == 0
        if terminated or truncated:
            break
    assert saw_throw


def test_same_seed_same_scene_and_outcomes():
    a, b = rollout(5), rollout(5)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]
    assert a[2:] == b[2:]
    c = rollout(6, attempts=1)
    assert not np.array_equal(a[0], c[0])


def test_bad_actions_raise_and_env_stays_usable():
    env = make()
    obs, _ = env.reset(seed=1)
    for action, field in [({"grasp_pixel": [300, 3], "rotation": 0}, "grasp pixel"),
                          ({"grasp_pixel": [3, 3], "rotation": 40}, "rotation index"),
                          ({"rotation": 1}, "grasp_pixel"), ("grasp!", "action")]:
        with pytest.raises(InvalidAction, match=field):
            env.step(action)
    action = HeuristicPolicy(seed=1).act(obs, env.unwrapped.throw_geometry())
    obs, *_ = env.step(action)
    assert env.observation_space.contains(obs)
    env.close()


def test_unstable_physics_marks_the_attempt_invalid(monkeypatch):
    env = make()
    obs, _ = env.reset(seed=2)
    sim = env.unwrapped.sim

    def explode(*args, **kwargs):
        raise SimulationUnstable("velocities exploded (test)")

    monkeypatch.setattr(sim, "grasp", explode)
    obs, reward, terminated, truncated, info = env.step({"grasp_pixel": [100, 100], "rotation": 0})
    # the session cannot go on, through no fault of the agent: a truncation, not a terminal state
    assert info["invalid"] and truncated and not terminated and reward == 0.0
    assert "grasp_success" not in info and "throw_success" not in info
    env.close()


def test_gymnasium_check_env_passes():
    from gymnasium.utils.env_checker import check_env

    env = make()
    check_env(env.unwrapped, skip_render_check=True)  # raises on any failed check
    env.close()


def test_info_is_plain_and_full_results_are_on_the_env():
    env = make(num_objects=2, max_attempts=6)
    obs, _ = env.reset(seed=11)
    policy = HeuristicPolicy(seed=11)
    for _ in range(12):
        obs, _, terminated, truncated, info = env.step(policy.act(obs, env.unwrapped.throw_geometry()))
        leaves = [info]
        while leaves:  # no dataclass, no NaN anywhere in info
            leaf = leaves.pop()
            if isinstance(leaf, dict):
                leaves.extend(leaf.values())
            elif isinstance(leaf, (list, tuple)):
                leaves.extend(leaf)
            else:
                assert leaf is None or isinstance(leaf, (bool, int, float, str, np.ndarray, np.generic)), type(leaf)
                assert not (isinstance(leaf, float) and np.isnan(leaf))
                assert not (isinstance(leaf, np.ndarray) and leaf.dtype.kind == "f" and np.isnan(leaf).any())
        if info["phase"] == 1:
            assert env.unwrapped.last_throw.success == info["throw_success"]
            break
        assert env.unwrapped.last_grasp.success == info["grasp_success"]
        if terminated or truncated:
            break
    env.close()


def test_render_gives_a_side_view():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # a scene, not a blank frame
    env.close()
