"""Tests of `cgtl_lr.physics.pead`, the projectile equation with linear air drag.

The reference for the landing point is an independent numerical integration
of the equations of motion (``solve_ivp``), not the closed form itself.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import lambertw

from cgtl_lr.physics import (
    GRAVITY,
    NoSolution,
    drag_coefficient,
    drag_coefficient_with_reason,
    flight_time,
    landing_distance,
    release_speed,
    release_speed_with_reason,
    trajectory,
)
from cgtl_lr.physics.ode import integrated_landing_distance

G = GRAVITY
DEG = np.pi / 180.0


def random_targets(n: int, seed: int, k_max: float = 0.1):
    """Targets across the ranges of the brief: m, k, angle, distance, height."""
    rng = np.random.default_rng(seed)
    mass = rng.uniform(0.01, 0.2, n)
    k = rng.uniform(0.0, k_max, n)
    angle = rng.uniform(30.0, 60.0, n) * DEG
    distance = rng.uniform(0.5, 2.0, n)
    height = rng.uniform(-0.5, 0.1, n)
    return distance, height, mass, k, angle


# ---------------------------------------------------------------------------
# Closed form vs ODE integration.
# ---------------------------------------------------------------------------


def test_closed_form_lands_on_target_per_ode():
    # Random sample plus the corners of the ranges (incl. k = 0 and the
    # strongest drag, k/m = 10 1/s).
    d, h, m, k, a = random_targets(100, seed=1)
    corners = np.array(
        np.meshgrid([0.5, 2.0], [-0.5, 0.1], [0.01, 0.2], [0.0, 0.1], [30 * DEG, 60 * DEG])
    ).reshape(5, -1)
    d, h, m, k, a = (np.concatenate([u, c]) for u, c in zip((d, h, m, k, a), corners))

    speed, reason = release_speed_with_reason(d, h, m, k, a)
    solved = reason == NoSolution.OK
    # All of these targets are reachable (heights <= 0.1 m are well below
    # x tan(a)/2 >= 0.14 m); a NaN here is a bug, not a skipped combination.
    assert solved.all(), np.unique(reason[~solved])

    x_ode = np.array(
        [integrated_landing_distance(*p) for p in zip(speed, a, h, m, k)]
    )
    err = np.abs(x_ode - d)
    assert np.all(np.isfinite(err))
    assert err.max() < 1e-6, err.max()
    # In practice the agreement is at the integrator's tolerance.
    assert err.max() < 1e-9, err.max()


def test_matches_lambert_w_textbook_formula():
    # tau = k t / m solves tau + exp(-tau) = 1 + C, so the textbook closed form
    # is tau = 1 + C + W0(-exp(-(1 + C))), v = k x / (m cos(a) (1 - exp(-tau))).
    # Check against scipy's W0 where that is well conditioned (C not tiny).
    d, h, m, k, a = random_targets(2000, seed=2)
    k = k + 0.02
    c = (d * np.tan(a) - h) * k**2 / (m**2 * G)
    assert np.all(c > 1e-3)
    tau_w = 1.0 + c + lambertw(-np.exp(-(1.0 + c)), 0).real
    v_w = k * d / (m * np.cos(a) * -np.expm1(-tau_w))
    np.testing.assert_allclose(release_speed(d, h, m, k, a), v_w, rtol=1e-10)


# ---------------------------------------------------------------------------
# Forward / inverse consistency.
# ---------------------------------------------------------------------------


def test_release_speed_and_trajectory_are_inverses():
    d, h, m, k, a = random_targets(20000, seed=3)
    v = release_speed(d, h, m, k, a)
    assert np.all(np.isfinite(v))

    # Landing distance (well conditioned everywhere) returns the target.
    np.testing.assert_allclose(landing_distance(v, a, h, m, k), d, rtol=0, atol=1e-11)

    # Trajectory at the flight time returns (distance, height).  Close to the
    # horizontal asymptote m v cos(a) / k the time itself is ill conditioned
    # (a 1-ulp change of distance moves it a lot), so leave those out.
    t = flight_time(d, v, a, m, k)
    well_conditioned = np.exp(-k / m * t) > 1e-6
    assert well_conditioned.mean() > 0.99
    x, y = trajectory(t, v, a, m, k)
    np.testing.assert_allclose(x, d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[well_conditioned], h[well_conditioned], rtol=0, atol=1e-9)


def test_trajectory_matches_eqs_5_6():
    t = np.linspace(0.0, 2.0, 41)
    v, a, m, k = 4.0, 50 * DEG, 0.08, 0.05
    x, y = trajectory(t, v, a, m, k)
    b = k / m
    x_ref = (m / k) * v * np.cos(a) * (1 - np.exp(-b * t))
    y_ref = (m / k) * (v * np.sin(a) + m * G / k) * (1 - np.exp(-b * t)) - (m * G / k) * t
    np.testing.assert_allclose(x, x_ref, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(y, y_ref, rtol=1e-12, atol=1e-12)


def test_trajectory_k0_is_the_parabola_and_continuous():
    t = np.linspace(0.0, 1.5, 31)
    v, a, m = 3.5, 40 * DEG, 0.05
    x, y = trajectory(t, v, a, m, 0.0)
    np.testing.assert_allclose(x, v * np.cos(a) * t, rtol=1e-15, atol=0)
    np.testing.assert_allclose(y, v * np.sin(a) * t - 0.5 * G * t**2, rtol=1e-14, atol=1e-15)
    # k = 1e-12 differs from k = 0 only by the (tiny) physical effect.
    x1, y1 = trajectory(t, v, a, m, 1e-12)
    np.testing.assert_allclose(x1, x, rtol=1e-10, atol=0)
    np.testing.assert_allclose(y1, y, rtol=0, atol=1e-10)
    assert np.all(x1[1:] < x[1:])  # drag does slow it down, even this little


def test_k0_release_speed_is_the_ideal_formula():
    d, h, _, _, a = random_targets(5000, seed=4)
    v = release_speed(d, h, 0.1, 0.0, a)
    v_ideal = d / np.cos(a) * np.sqrt(G / (2.0 * (d * np.tan(a) - h)))
    np.testing.assert_allclose(v, v_ideal, rtol=4e-16 * 8, atol=0)
    # Exactly the familiar sqrt(g x) for 45 degrees at the release height.
    assert release_speed(1.0, 0.0, 0.1, 0.0, np.pi / 4) == pytest.approx(np.sqrt(G), rel=1e-15)


@pytest.mark.parametrize("k_small", [1e-12, 1e-100, 1e-200, 5e-324])
def test_release_speed_continuous_as_k_to_0(k_small):
    d, h, m, _, a = random_targets(2000, seed=5)
    v0 = release_speed(d, h, m, 0.0, a)
    v1 = release_speed(d, h, m, k_small, a)
    assert np.all(np.isfinite(v1))
    assert np.all(v1 >= v0)  # any drag needs at least the drag-free speed
    # Relative effect of drag ~ (k/m) t / 3 <= 1e-12 / 0.01 * 1: tiny.
    np.testing.assert_allclose(v1, v0, rtol=1e-9, atol=0)
    # First-order check at k = 1e-12 against a finite difference at 1e-6.
    if k_small == 1e-12:
        dv = (release_speed(d, h, m, 1e-6, a) - v0) / 1e-6
        np.testing.assert_allclose((v1 - v0) / k_small, dv, rtol=1e-3)


def test_accuracy_against_high_precision_closed_form():
    # 50-digit evaluation of tau = 1 + C + W0(-exp(-1-C)) from C ~ 1e-17 (near
    # the branch point, where the textbook formula cancels) to C ~ 1e3.
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 50
    d, h, m, a = 1.3, -0.2, 0.01, 45 * DEG
    ks = [1e-9, 1e-6, 1e-4, 1e-3, 3e-3, 1e-2, 2e-2, 4e-2, 5e-2, 0.1, 0.3, 1.0]
    for k in ks:
        drop = mpmath.mpf(d) * mpmath.tan(mpmath.mpf(a)) - mpmath.mpf(h)
        beta = mpmath.mpf(k) / mpmath.mpf(m)
        c = drop * beta**2 / mpmath.mpf(G)
        tau = 1 + c + mpmath.lambertw(-mpmath.exp(-1 - c)).real
        v_ref = beta * d / (mpmath.cos(mpmath.mpf(a)) * (-mpmath.expm1(-tau)))
        assert release_speed(d, h, m, k, a) == pytest.approx(float(v_ref), rel=2e-15), k


def test_flight_time_and_landing_distance_k0():
    v, a, m = 4.0, 35 * DEG, 0.1
    assert flight_time(1.2, v, a, m, 0.0) == pytest.approx(1.2 / (v * np.cos(a)), rel=1e-15)
    for hgt in [-0.7, -0.1, 0.0, 0.2]:
        vy = v * np.sin(a)
        t = (vy + np.sqrt(vy**2 - 2 * G * hgt)) / G
        assert landing_distance(v, a, hgt, m, 0.0) == pytest.approx(v * np.cos(a) * t, rel=1e-14)
    # Above the apex: no crossing.
    apex = (v * np.sin(a)) ** 2 / (2 * G)
    assert np.isnan(landing_distance(v, a, apex + 1e-6, m, 0.0))
    assert np.isnan(landing_distance(v, a, 0.3, m, 0.05))  # drag lowers the apex
    # Beyond the horizontal asymptote m v cos(a) / k: never reached.
    k = 0.05
    x_inf = m * v * np.cos(a) / k
    assert np.isfinite(flight_time(0.999 * x_inf, v, a, m, k))
    assert np.isnan(flight_time(x_inf, v, a, m, k))
    assert np.isnan(flight_time(1.5, v, a, -m, k))


def test_landing_distance_against_ode():
    rng = np.random.default_rng(6)
    v = rng.uniform(1.0, 8.0, 12)
    a = rng.uniform(-20, 80, 12) * DEG
    h = rng.uniform(-1.0, 0.2, 12)
    m = rng.uniform(0.01, 0.2, 12)
    k = rng.uniform(0.0, 0.1, 12)
    x = landing_distance(v, a, h, m, k)
    x_ode = np.array([integrated_landing_distance(*p) for p in zip(v, a, h, m, k)])
    np.testing.assert_array_equal(np.isnan(x), np.isnan(x_ode))
    assert np.isfinite(x).sum() >= 8
    np.testing.assert_allclose(x, x_ode, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------
# No-solution cases of release_speed.
# ---------------------------------------------------------------------------


def test_release_speed_above_release_line():
    d, a = 1.0, 40 * DEG
    line = d * np.tan(a)
    v, r = release_speed_with_reason(d, [line, line + 0.2, 2 * line], 0.1, 0.02, a)
    assert np.all(np.isnan(v))
    assert np.all(r == NoSolution.TARGET_ABOVE_RELEASE_LINE)
    # Just below the line a (fast) solution exists for k = 0, on the ascending
    # branch though; far below it, on the descending branch.
    _, r = release_speed_with_reason(d, [line - 1e-3, 0.0], 0.1, 0.0, a)
    assert list(r) == [NoSolution.ASCENDING_BRANCH, NoSolution.OK]


def test_release_speed_ascending_branch_k0_boundary():
    # Drag-free: descending iff height <= x tan(a) / 2.
    d, a = 1.0, 50 * DEG
    half = 0.5 * d * np.tan(a)
    v, r = release_speed_with_reason(d, [half - 1e-9, half + 1e-9], 0.1, 0.0, a)
    assert r[0] == NoSolution.OK and np.isfinite(v[0])
    assert r[1] == NoSolution.ASCENDING_BRANCH and np.isnan(v[1])


def test_release_speed_ascending_branch_with_drag():
    # Points of one known drag trajectory: before the apex -> ASCENDING_BRANCH,
    # after it -> OK with the same speed back.
    v, a, m, k = 5.0, 55 * DEG, 0.03, 0.06
    b = k / m
    t_apex = np.log1p(b * v * np.sin(a) / G) / b
    t = np.array([0.3, 0.7, 0.95, 1.05, 1.5, 2.5]) * t_apex
    x, y = trajectory(t, v, a, m, k)
    speed, r = release_speed_with_reason(x, y, m, k, a)
    before = t < t_apex
    assert np.all(r[before] == NoSolution.ASCENDING_BRANCH)
    assert np.all(np.isnan(speed[before]))
    assert np.all(r[~before] == NoSolution.OK)
    np.testing.assert_allclose(speed[~before], v, rtol=1e-12)


@pytest.mark.parametrize(
    "distance, height, mass, k, angle",
    [
        (0.0, -0.1, 0.1, 0.01, 0.7),  # distance <= 0
        (-1.0, -0.1, 0.1, 0.01, 0.7),
        (1.0, -0.1, 0.0, 0.01, 0.7),  # mass <= 0
        (1.0, -0.1, -0.1, 0.01, 0.7),
        (1.0, -0.1, 0.1, -0.01, 0.7),  # k < 0
        (1.0, -0.1, 0.1, 0.01, 0.0),  # angle outside (0, pi/2)
        (1.0, -0.1, 0.1, 0.01, np.pi / 2),
        (1.0, -0.1, 0.1, 0.01, -0.3),
        (1.0, -0.1, 0.1, 0.01, 2.0),
        (np.nan, -0.1, 0.1, 0.01, 0.7),  # non-finite
        (1.0, np.inf, 0.1, 0.01, 0.7),
        (1.0, -0.1, 0.1, np.inf, 0.7),
    ],
)
def test_release_speed_invalid_input(distance, height, mass, k, angle):
    v, r = release_speed_with_reason(distance, height, mass, k, angle)
    assert np.isnan(v)
    assert r == NoSolution.INVALID_INPUT
    assert np.isnan(release_speed(distance, height, mass, k, angle))
    v_lm, r_lm = release_speed_with_reason(distance, height, mass, k, angle, method="lm")
    assert np.isnan(v_lm) and r_lm == NoSolution.INVALID_INPUT


def test_invalid_gravity_and_method():
    _, r = release_speed_with_reason(1.0, -0.1, 0.1, 0.01, 0.7, g=0.0)
    assert r == NoSolution.INVALID_INPUT
    with pytest.raises(ValueError):
        release_speed(1.0, -0.1, 0.1, 0.01, 0.7, method="newton")


def test_large_c_strong_drag():
    # tau large (k/m = 50 1/s): finite, consistent, hits the target.
    d, h, m, k, a = 1.0, -0.5, 0.01, 0.5, 30 * DEG
    v = release_speed(d, h, m, k, a)
    assert np.isfinite(v) and v > 10 * release_speed(d, h, m, 0.0, a)
    assert landing_distance(v, a, h, m, k) == pytest.approx(d, abs=1e-10)
    assert integrated_landing_distance(v, a, h, m, k) == pytest.approx(d, abs=1e-7)


# ---------------------------------------------------------------------------
# drag_coefficient.
# ---------------------------------------------------------------------------


def test_drag_coefficient_recovers_k():
    d, h, m, k, a = random_targets(20000, seed=7)
    k[:200] = 0.0  # include drag-free throws
    v = release_speed(d, h, m, k, a)
    k_rec, r = drag_coefficient_with_reason(v, d, h, m, a)
    assert np.all(r == NoSolution.OK)
    np.testing.assert_allclose(k_rec, k, rtol=0, atol=1e-8)
    # Far better than required in practice.
    assert np.max(np.abs(k_rec - k)) < 1e-12
    assert np.all(k_rec >= 0.0)


def test_drag_coefficient_from_forward_model():
    # Throws generated by the forward model: landing point of a given speed.
    rng = np.random.default_rng(8)
    n = 500
    v = rng.uniform(2.0, 6.0, n)
    a = rng.uniform(30, 60, n) * DEG
    h = rng.uniform(-0.5, 0.1, n)
    m = rng.uniform(0.01, 0.2, n)
    k = rng.uniform(0.0, 0.1, n)
    x = landing_distance(v, a, h, m, k)
    assert np.all(np.isfinite(x))
    np.testing.assert_allclose(drag_coefficient(v, x, h, m, a), k, rtol=0, atol=1e-8)


def test_drag_coefficient_no_solution_reasons():
    d, h, m, a = 1.2, -0.2, 0.05, 45 * DEG
    v_free = release_speed(d, h, m, 0.0, a)
    # Slower than drag-free yet it got there: even without drag it would have
    # fallen short, so no k >= 0 explains it.
    k_, r = drag_coefficient_with_reason(v_free * 0.99, d, h, m, a)
    assert np.isnan(k_) and r == NoSolution.FARTHER_THAN_DRAG_FREE
    # Exactly the drag-free speed -> k = 0 (up to rounding).
    assert drag_coefficient(v_free, d, h, m, a) == pytest.approx(0.0, abs=1e-12)
    # Faster still -> k grows with the speed needed to reach the same point.
    k_a, k_b = drag_coefficient([v_free * 1.05, v_free * 1.2], d, h, m, a)
    assert 0.0 < k_a < k_b
    k_, r = drag_coefficient_with_reason(2.0, d, d * np.tan(a) + 0.1, m, a)
    assert np.isnan(k_) and r == NoSolution.TARGET_ABOVE_RELEASE_LINE

    # A point on the ascending part of a drag trajectory.
    v, kk = 5.0, 0.03
    b = kk / m
    t_apex = np.log1p(b * v * np.sin(a) / G) / b
    x, y = trajectory(0.5 * t_apex, v, a, m, kk)
    k_, r = drag_coefficient_with_reason(v, x, y, m, a)
    assert np.isnan(k_) and r == NoSolution.ASCENDING_BRANCH
    x, y = trajectory(1.5 * t_apex, v, a, m, kk)
    assert drag_coefficient(v, x, y, m, a) == pytest.approx(kk, abs=1e-12)

    invalid = [
        (0.0, d, h, m, a),
        (-1.0, d, h, m, a),
        (np.nan, d, h, m, a),
        (3.0, 0.0, h, m, a),
        (3.0, d, h, 0.0, a),
        (3.0, d, h, m, 0.0),
        (3.0, d, h, m, np.pi / 2),
        (3.0, d, np.inf, m, a),
    ]
    for args in invalid:
        k_, r = drag_coefficient_with_reason(*args)
        assert np.isnan(k_) and r == NoSolution.INVALID_INPUT, args


# ---------------------------------------------------------------------------
# Broadcasting, shapes, blocks.
# ---------------------------------------------------------------------------


def test_scalar_in_scalar_out():
    v, r = release_speed_with_reason(1.0, -0.2, 0.1, 0.02, 0.8)
    assert np.ndim(v) == 0 and np.ndim(r) == 0
    assert isinstance(v, np.floating) and isinstance(r, np.integer)
    for out in (
        release_speed(1.0, -0.2, 0.1, 0.02, 0.8),
        drag_coefficient(3.5, 1.0, -0.2, 0.1, 0.8),
        flight_time(1.0, 3.5, 0.8, 0.1, 0.02),
        landing_distance(3.5, 0.8, -0.2, 0.1, 0.02),
        *trajectory(0.3, 3.5, 0.8, 0.1, 0.02),
    ):
        assert np.ndim(out) == 0 and np.isfinite(out)


def test_outer_broadcasting():
    d = np.linspace(0.5, 2.0, 4)[:, None]
    h = np.linspace(-0.5, 0.1, 3)[None, :]
    v, r = release_speed_with_reason(d, h, 0.05, 0.03, 0.7)
    assert v.shape == (4, 3) and r.shape == (4, 3)
    assert r.dtype == np.int8
    # Each element equals the scalar call.
    for i in range(4):
        for j in range(3):
            assert v[i, j] == release_speed(d[i, 0], h[0, j], 0.05, 0.03, 0.7)
    assert drag_coefficient(v, d, h, 0.05, 0.7).shape == (4, 3)
    assert landing_distance(v, 0.7, h, 0.05, 0.03).shape == (4, 3)
    assert flight_time(d, v, 0.7, 0.05, 0.03).shape == (4, 3)
    x, y = trajectory(np.ones((4, 1)), np.ones((1, 3)), 0.7, 0.05, 0.03)
    assert x.shape == y.shape == (4, 3)
    assert release_speed(d, h, 0.05, 0.03, 0.7, method="lm").shape == (4, 3)


def test_blockwise_matches_small_calls():
    # More elements than one processing block, with a 2-D shape.
    d, h, m, k, a = random_targets(70001, seed=9)
    big = release_speed(d, h, m, k, a)
    parts = [
        release_speed(*(u[i : i + 1000] for u in (d, h, m, k, a)))
        for i in range(0, d.size, 1000)
    ]
    np.testing.assert_array_equal(big, np.concatenate(parts))
    d2, h2 = d[:70000].reshape(700, 100), h[:70000].reshape(700, 100)
    shaped = release_speed(d2, h2, 0.05, 0.03, 0.8)
    assert shaped.shape == (700, 100)
    flat = release_speed(d2.ravel(), h2.ravel(), 0.05, 0.03, 0.8)
    np.testing.assert_array_equal(shaped.ravel(), flat)


# ---------------------------------------------------------------------------
# Levenberg-Marquardt reference method.
# ---------------------------------------------------------------------------


def test_lm_agrees_with_closed_form():
    d, h, m, k, a = random_targets(8, seed=10)
    extra = (1.0, -0.3, 0.05, 0.0, 0.8)  # plus a drag-free target
    d, h, m, k, a = (np.append(u, e) for u, e in zip((d, h, m, k, a), extra))
    v_cf = release_speed(d, h, m, k, a)
    v_lm, r_lm = release_speed_with_reason(d, h, m, k, a, method="lm")
    assert np.all(r_lm == NoSolution.OK)
    np.testing.assert_allclose(v_lm, v_cf, rtol=0, atol=1e-6)
    np.testing.assert_allclose(v_lm, v_cf, rtol=1e-10)


def test_lm_reasons():
    d, a = 1.0, 50 * DEG
    line = d * np.tan(a)
    heights = [line + 0.1, 0.75 * line, -0.2]
    _, r = release_speed_with_reason(d, heights, 0.1, 0.0, a, method="lm")
    assert list(r) == [
        NoSolution.TARGET_ABOVE_RELEASE_LINE,
        NoSolution.ASCENDING_BRANCH,
        NoSolution.OK,
    ]


def test_held_release_is_pead_from_where_the_held_centre_leaves():
    """An object held ahead of the tool point and released faster at a steeper angle: the
    speed PE-AD gives for held_release's geometry, times f, lands it on the target, and no
    lever (NaN, or longer than MAX_LEVER) leaves the geometry as it was."""
    from cgtl_lr.physics import held_release
    from cgtl_lr.physics.lever import MAX_LEVER

    d, h, a, m, k = 0.62, -0.42, np.pi / 4, 0.05, 0.02
    offset, velocity = np.array([0.04, 0.0, -0.01]), np.array([-0.03, 0.0, 0.12])
    d2, h2, a2, f = held_release(d, h, a, offset, velocity)
    assert d2 == pytest.approx(d - 0.04) and h2 == pytest.approx(h + 0.01)
    assert a2 > a and f > 1.0
    tool_speed = release_speed(d2, h2, m, k, a2) / f
    assert landing_distance(f * tool_speed, a2, h2, m, k) == pytest.approx(d2, abs=1e-9)
    assert landing_distance(tool_speed, a, h, m, k) < d - 0.02  # the tool point's own flight: short
    assert held_release(d, h, a, np.full(3, np.nan), velocity) == (d, h, a, 1.0)
    assert held_release(d, h, a, np.array([MAX_LEVER + 0.01, 0, 0]), velocity) == (d, h, a, 1.0)
