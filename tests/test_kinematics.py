"""The MJCF UR3 equals Universal Robots' DH model, and the planner respects its limits."""

import mujoco
import numpy as np
import pytest

from cgtl_lr.sim import kinematics as kin
from cgtl_lr.sim import planning
from cgtl_lr.sim.cell import SCENE_XML


@pytest.fixture(scope="module")
def ur3():
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    return model, mujoco.MjData(model)


def test_joint_names_and_sites(ur3):
    model, _ = ur3
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(6)]
    assert names == list(kin.JOINT_NAMES)
    for site in ("base", "flange", "ft_site", "tcp"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site) >= 0


def test_flange_matches_dh_forward_kinematics(ur3):
    model, data = ur3
    flange = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "flange")
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "base")
    rng = np.random.default_rng(0)
    worst_p, worst_r = 0.0, 0.0
    for _ in range(200):
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        data.qpos[:6] = q
        mujoco.mj_kinematics(model, data)
        base_r = data.site_xmat[base].reshape(3, 3)
        p = base_r.T @ (data.site_xpos[flange] - data.site_xpos[base])
        r = base_r.T @ data.site_xmat[flange].reshape(3, 3)
        dh = kin.flange_pose(q)
        worst_p = max(worst_p, np.linalg.norm(p - dh[:3, 3]))
        worst_r = max(worst_r, np.abs(r - dh[:3, :3]).max())
    assert worst_p < 1e-3  # the bound; in fact it agrees to float precision
    assert worst_p < 1e-9 and worst_r < 1e-9


def test_zero_configuration_matches_published_flange_position():
    # models/ur3/README.md: at q = 0 the flange sits at (a2 + a3, -(d4 + d6), d1 - d5).
    np.testing.assert_allclose(kin.flange_pose(np.zeros(6))[:3, 3], [-0.4569, -0.19425, 0.06655],
                               atol=1e-9)


def test_link_masses_are_urs(ur3):
    model, _ = ur3
    masses = [model.body(n).mass[0] for n in ("shoulder_link", "upper_arm_link", "forearm_link",
                                               "wrist_1_link", "wrist_2_link", "wrist_3_link")]
    np.testing.assert_allclose(masses, [2.0, 3.42, 1.26, 0.8, 0.8, 0.35])


def test_inverse_kinematics_round_trip():
    rng = np.random.default_rng(1)
    offset = np.array([0.0, 0.0, 0.1675])
    home = np.array([2.758, -1.654, 1.698, -1.614, -1.571, 2.758])
    for _ in range(20):
        q_true = home + rng.normal(0, 0.2, 6)
        target = kin.tool_pose(q_true, offset)
        res = kin.inverse_kinematics(target, home, offset, max_iterations=200)
        assert res.success
        np.testing.assert_allclose(kin.tool_pose(res.q, offset), target, atol=1e-4)


def test_free_moves_stay_under_joint_speed_limits():
    rng = np.random.default_rng(2)
    for _ in range(10):
        a, b = rng.uniform(-3, 3, 6), rng.uniform(-3, 3, 6)
        traj = planning.joint_move(a, b, 0.002, speed_scale=1.0)
        assert np.all(np.abs(traj.qd) <= kin.JOINT_SPEED_LIMITS + 1e-9)
        np.testing.assert_allclose(traj.q[-1], b, atol=1e-9)
