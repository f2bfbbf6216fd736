"""Projectile equation with linear (Stokes) air drag, PE-AD.

The paper (Sec. II-B, Eqs. 5-6) models a thrown object of mass ``m`` [kg]
with a drag force ``-k * velocity`` (``k`` in N s/m):

    x(t) = (m/k) v cos(a) (1 - exp(-k t/m))                          (Eq. 5)
    y(t) = (m/k) (v sin(a) + m g/k) (1 - exp(-k t/m)) - (m g/k) t    (Eq. 6)

with ``x`` the horizontal distance and ``y`` the height, both relative to the
release point [m], ``v`` the release speed [m/s], ``a`` the release elevation
angle [rad] and ``g`` gravity [m/s^2].

Everything here is vectorised with numpy broadcasting (float64).  Scalar
inputs give numpy scalars back; impossible cases give NaN, and the
``*_with_reason`` variants say why with a :class:`NoSolution` code.

Notation used throughout
------------------------
``beta = k/m`` [1/s] is the drag rate and ``tau = beta t`` the dimensionless
time.  Eqs. 5-6 divide by ``k`` and break down as ``k -> 0``, so we write
them in a form that is finite and accurate for every ``k >= 0``::

    x(t) = v cos(a) t ex(tau)
    y(t) = v sin(a) t ex(tau) - g t^2 chi(tau)

    ex(tau)  = (1 - exp(-tau)) / tau            -> 1    as tau -> 0
    chi(tau) = (tau - 1 + exp(-tau)) / tau^2    -> 1/2  as tau -> 0

``k = 0`` then gives the ideal parabola exactly.  ``t_eff = t ex(tau)`` (the
"drag-shortened" time, ``x = v cos(a) t_eff``) appears often below.

Inverse problem for a fixed angle (derivation of the closed form)
-----------------------------------------------------------------
Eliminating ``v cos(a) = x / t_eff`` from Eq. 6 gives, for a target
``(x, h)``::

    x tan(a) - h = (g / beta^2) (tau - 1 + exp(-tau))

so with ``A = x tan(a) - h`` (the drop below the release line) and
``C = A beta^2 / g = A k^2 / (m^2 g)``::

    tau + exp(-tau) = 1 + C.

Putting ``u = tau - (1 + C)`` turns this into ``u exp(u) = -exp(-(1 + C))``,
whose root with ``tau > 0`` is the principal branch ``u = W0(.)``, hence::

    tau = 1 + C + W0(-exp(-(1 + C))),    v = x / (cos(a) t_eff).

(The other real root, on ``W_-1``, has ``tau < 0``.)  Evaluating this
literally is inaccurate: for small ``C`` the argument sits near the branch
point ``-1/e`` where ``W0 ~ -1`` and ``1 + W0`` cancels, and at ``k = 0`` it is
``0/0``.  We therefore evaluate the same closed form in the rescaled variable
``q = tau / s`` with ``s = sqrt(2 C) = beta sqrt(2 A / g)``, which satisfies::

    q^2 chi(s q) = 1/2,     q -> 1 as s -> 0,

(the defining equation of the W0 expression above, divided by ``s^2``).  For
``s <= 0.5`` a 16-term power series of ``q(s)``, obtained by exact series
reversion, is accurate to rounding; for larger ``s`` one Halley step from a
series / large-``C`` asymptotic start reaches full precision.  The flight time
is then ``t = q sqrt(2 A / g)``, finite for every ``k >= 0``.
(``scipy.special.lambertw`` is not used: it is complex-valued, slower, and
would still leave the cancellation in ``1 + W0``.)

Descending branch
-----------------
The vertical velocity is ``(v sin(a) + g/beta) exp(-tau) - g/beta``; it is
``<= 0`` at the target exactly when ``4 sinh^2(tau/2) >= beta^2 x tan(a)/g``,
i.e. (dividing by ``beta^2``) when ``t sinhc(tau/2) >= sqrt(x tan(a)/g)`` with
``sinhc(z) = sinh(z)/z``.  For ``k = 0`` this is the familiar ``h <= x tan(a)/2``.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np
import scipy.optimize

__all__ = [
    "GRAVITY",
    "NoSolution",
    "trajectory",
    "release_speed",
    "release_speed_with_reason",
    "drag_coefficient",
    "drag_coefficient_with_reason",
    "flight_time",
    "landing_distance",
]

#: Gravitational acceleration of the cell [m/s^2]: the one value every module uses.
GRAVITY = 9.81


class NoSolution(IntEnum):
    """Why an inverse solve gave NaN (``OK`` when it did not).

    The ``*_with_reason`` functions return these as an ``int8`` array; compare
    with the members directly (``reason == NoSolution.OK``).
    """

    #: A solution was found.
    OK = 0
    #: Some input is non-finite or out of its domain: mass <= 0, k < 0,
    #: distance <= 0, speed <= 0, g <= 0, or angle outside (0, pi/2); or the
    #: inputs are so extreme that the answer overflows float64.
    INVALID_INPUT = 1
    #: The target is on or above the release line (height >= distance *
    #: tan(angle)); every trajectory stays strictly below that line.
    TARGET_ABOVE_RELEASE_LINE = 2
    #: The only trajectory through the target (at this angle) passes it
    #: before the apex, i.e. on the ascending branch.
    ASCENDING_BRANCH = 3
    #: ``drag_coefficient`` only: the throw passed above the drag-free
    #: parabola of its release speed, which no k >= 0 explains.
    FARTHER_THAN_DRAG_FREE = 4
    #: ``method="lm"`` only: the Levenberg-Marquardt iteration did not converge.
    NOT_CONVERGED = 5


# ---------------------------------------------------------------------------
# Accurate auxiliary functions of the dimensionless time tau = k t / m.
# ---------------------------------------------------------------------------

# chi(tau) = sum_{n>=0} (-tau)^n / (n+2)!.  For |tau| < 0.5 the 15 terms below
# truncate at < 1e-18 relative; above it the direct formula loses < 5 ulp.
_CHI_SERIES_MAX = 0.5
_CHI_COEFFS = np.array([(-1.0) ** n / math.factorial(n + 2) for n in range(15)])

# q(s) = tau/s for the landing equation q^2 chi(s q) = 1/2, from exact
# (rational) series reversion; the coefficients decay like ~0.22^n, so 16
# terms are accurate to rounding for s <= 0.5.
_Q_SERIES = np.array(
    [
        1.0,
        1.0 / 6.0,
        1.0 / 36.0,
        1.0 / 270.0,
        1.0 / 4320.0,
        -1.0 / 17010.0,
        -139.0 / 5443200.0,
        -1.0 / 204120.0,
        -2.428276122977769e-07,
        1.85406221071516e-07,
        7.542464855411896e-08,
        1.47216272806884e-08,
        5.159887341078076e-10,
        -7.32986413160022e-10,
        -2.921357345635569e-10,
        -5.717312238897994e-11,
    ]
)
_Q_SERIES_MAX = 0.5  # below: the series is the answer; above: Halley.
_Q_GUESS_SWITCH = 2.2  # Halley start: series below, large-C asymptotic above.
# Start error < 3e-6, so one cubic Halley step reaches rounding (checked
# against a 50-digit reference over s in [0.5, 1e3]: <= 2 ulp).
_HALLEY_STEPS = 1

# drag_coefficient: Newton steps on a convex function from the right; checked
# to converge to rounding over Psi - 1/2 in [1e-16, 1e8].
_DRAG_NEWTON_STEPS = 5
# Rounding slack (relative to psi = 1/2) before a throw counts as landing
# farther than the drag-free parabola.
_DRAG_FREE_TOL = 16.0 * np.finfo(np.float64).eps

# landing_distance: Newton on a concave function; iterate until the step is
# below a few ulp (with a cap, since convergence is only linear when the
# target height equals the apex height).
_LANDING_MAX_STEPS = 60


def _horner(coeffs: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Evaluate ``sum_i coeffs[i] z^i`` (Horner, vectorised)."""
    out = np.full_like(z, coeffs[-1])
    for c in coeffs[-2::-1]:
        out *= z
        out += c
    return out


def _ex(tau: np.ndarray) -> np.ndarray:
    """``(1 - exp(-tau)) / tau``, with the limit 1 at ``tau = 0``.

    ``expm1`` keeps full relative accuracy for small ``tau``, so only the exact
    zero needs special treatment.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        out = -np.expm1(-tau) / tau
    return np.where(tau == 0.0, 1.0, out)


def _chi(tau: np.ndarray) -> np.ndarray:
    """``(tau - 1 + exp(-tau)) / tau^2``, with the limit 1/2 at ``tau = 0``.

    The direct formula cancels catastrophically for small ``tau`` (it is a
    difference of two nearly equal numbers of size ``tau``), so a Taylor
    series is used there.
    """
    series = _horner(_CHI_COEFFS, tau)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        direct = (tau + np.expm1(-tau)) / (tau * tau)
    return np.where(np.abs(tau) < _CHI_SERIES_MAX, series, direct)


def _sinhc(z: np.ndarray) -> np.ndarray:
    """``sinh(z)/z`` with the limit 1 at ``z = 0`` (inf for huge ``z``)."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        out = np.sinh(z) / z
    return np.where(z == 0.0, 1.0, out)


def _log1p_ratio(r: np.ndarray) -> np.ndarray:
    """``log1p(r) / r`` with the limit 1 at ``r = 0``."""
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.log1p(r) / r
    return np.where(r == 0.0, 1.0, out)


def _as_float_arrays(*args):
    """Broadcast the inputs against each other as float64 arrays."""
    return np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in args))


def _scalar_if_0d(a: np.ndarray):
    """Return numpy scalars for 0-d results, arrays otherwise."""
    return a[()] if a.ndim == 0 else a


# Elementwise kernels run on blocks of this many elements: the ~100 numpy
# temporaries of a block then stay in cache, ~1.5x faster than whole arrays.
_BLOCK = 32768


def _blockwise(kernel, *args):
    """Broadcast ``args`` to float64 and apply an elementwise ``kernel``.

    ``kernel`` takes 1-D float64 arrays of equal length and returns a tuple
    of arrays of that length.  The inputs are flattened and processed in
    blocks of :data:`_BLOCK` elements (a loop over blocks, not elements); the
    outputs get the broadcast shape back, and 0-d results become numpy
    scalars.
    """
    arrays = _as_float_arrays(*args)
    shape = arrays[0].shape
    size = arrays[0].size
    flat = [np.ravel(a) for a in arrays]  # copies broadcast views once
    if size <= _BLOCK:
        outs = kernel(*flat)
    else:
        outs = None
        for start in range(0, size, _BLOCK):
            stop = start + _BLOCK
            part = kernel(*(f[start:stop] for f in flat))
            if outs is None:
                outs = tuple(np.empty(size, dtype=r.dtype) for r in part)
            for out, r in zip(outs, part):
                out[start:stop] = r
    return tuple(_scalar_if_0d(out.reshape(shape)) for out in outs)


def _finite(*arrays) -> np.ndarray:
    """Elementwise: all arrays finite."""
    ok = np.isfinite(arrays[0])
    for a in arrays[1:]:
        ok &= np.isfinite(a)
    return ok


# ---------------------------------------------------------------------------
# Forward model.
# ---------------------------------------------------------------------------


def trajectory(t, speed, angle, mass, k, g=GRAVITY):
    """Position of the object at time ``t`` after release (Eqs. 5-6).

    Parameters
    ----------
    t : array_like
        Time since release [s].
    speed : array_like
        Release speed ``||v||`` [m/s].
    angle : array_like
        Release elevation angle [rad].
    mass : array_like
        Object mass [kg], > 0.
    k : array_like
        Air-resistance coefficient [N s/m], >= 0 (``k = 0``: no drag).
    g : array_like, optional
        Gravitational acceleration [m/s^2].

    Returns
    -------
    x, y : ndarray or numpy scalar
        Horizontal distance and height relative to the release point [m],
        broadcast over all inputs.  NaN where ``mass <= 0`` or ``k < 0``.

    Notes
    -----
    Evaluated as ``x = v cos(a) t ex(tau)``, ``y = v sin(a) t ex(tau) -
    g t^2 chi(tau)`` with ``tau = k t / m`` (see the module docstring), which
    is algebraically Eqs. 5-6 but has no ``1/k``; it is accurate to a few ulp
    of each term for every ``k >= 0``, including exactly 0.
    """
    return _blockwise(_trajectory_kernel, t, speed, angle, mass, k, g)


def _trajectory_kernel(t, speed, angle, mass, k, g):
    """Elementwise body of :func:`trajectory`."""
    bad = ~((mass > 0.0) & (k >= 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = (k / mass) * t
    t_eff = t * _ex(tau)
    x = speed * np.cos(angle) * t_eff
    y = speed * np.sin(angle) * t_eff - g * t * t * _chi(tau)
    return np.where(bad, np.nan, x), np.where(bad, np.nan, y)


def flight_time(distance, speed, angle, mass, k):
    """Time [s] at which the object reaches horizontal ``distance`` [m].

    Parameters
    ----------
    distance : array_like
        Horizontal distance from the release point [m], >= 0.
    speed : array_like
        Release speed [m/s], > 0.
    angle : array_like
        Release elevation angle [rad], in (-pi/2, pi/2).
    mass : array_like
        Object mass [kg], > 0.
    k : array_like
        Air-resistance coefficient [N s/m], >= 0.

    Returns
    -------
    ndarray or numpy scalar
        Flight time [s]; NaN for invalid inputs or where drag stops the object
        before ``distance`` (the horizontal asymptote ``m v cos(a) / k``).

    Notes
    -----
    Inverting Eq. 5: with ``r = k x / (m v cos(a))``, ``t = -(m/k) log(1 - r)``,
    written as ``t = x / (v cos(a)) * (-log1p(-r) / r)`` so ``k = 0`` is exact.
    """
    return _blockwise(_flight_time_kernel, distance, speed, angle, mass, k)[0]


def _flight_time_kernel(distance, speed, angle, mass, k):
    """Elementwise body of :func:`flight_time`."""
    valid = (
        _finite(distance, speed, angle, mass, k)
        & (distance >= 0.0)
        & (speed > 0.0)
        & (np.abs(angle) < 0.5 * np.pi)
        & (mass > 0.0)
        & (k >= 0.0)
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        t_ideal = distance / (speed * np.cos(angle))  # drag-free time
        r = (k / mass) * t_ideal
        t = t_ideal * _log1p_ratio(-r)
    valid &= r < 1.0
    return (np.where(valid, t, np.nan),)


def landing_distance(speed, angle, height, mass, k, g=GRAVITY):
    """Horizontal distance [m] where the trajectory descends through ``height``.

    Parameters
    ----------
    speed : array_like
        Release speed [m/s], >= 0.
    angle : array_like
        Release elevation angle [rad], in [-pi/2, pi/2].
    height : array_like
        Height of the landing plane relative to the release point [m]
        (negative = below the release point).
    mass : array_like
        Object mass [kg], > 0.
    k : array_like
        Air-resistance coefficient [N s/m], >= 0.
    g : array_like, optional
        Gravitational acceleration [m/s^2], > 0.

    Returns
    -------
    ndarray or numpy scalar
        Distance [m] of the crossing after the apex; NaN where ``height`` is
        above the apex or inputs are invalid.

    Notes
    -----
    ``y(t) - height`` is concave in ``t`` (``y'' = -(g + beta v sin a)
    exp(-tau) < 0``), so Newton's method started past the apex converges
    monotonically to the descending root after its first step.  The start is
    the drag-free landing time, which lies after the (earlier) drag apex.
    """
    return _blockwise(_landing_kernel, speed, angle, height, mass, k, g)[0]


def _landing_kernel(speed, angle, height, mass, k, g):
    """Elementwise body of :func:`landing_distance` (same-shaped arrays)."""
    valid = (
        _finite(speed, angle, height, mass, k, g)
        & (speed >= 0.0)
        & (np.abs(angle) <= 0.5 * np.pi)
        & (mass > 0.0)
        & (k >= 0.0)
        & (g > 0.0)
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        beta = k / mass
        vx = speed * np.cos(angle)
        vy = speed * np.sin(angle)

        # Apex (t = 0 when thrown downwards); drag lowers and advances it.
        t_apex = np.maximum(vy, 0.0) / g * _log1p_ratio(beta * np.maximum(vy, 0.0) / g)
        _, y_apex = _trajectory_kernel(t_apex, speed, angle, mass, k, g)
        valid &= height <= y_apex

        # Drag-free landing time: past the drag apex; the discriminant is >= 0
        # wherever the height is below the drag apex (which is lower).
        t = (vy + np.sqrt(np.maximum(vy * vy - 2.0 * g * height, 0.0))) / g
        t = np.where(valid, t, 0.0)

        active = np.flatnonzero(valid)
        for _ in range(_LANDING_MAX_STEPS):
            if active.size == 0:
                break
            ta, ba, vya, ga = t[active], beta[active], vy[active], g[active]
            tau = ba * ta
            ex = _ex(tau)
            f = vya * ta * ex - ga * ta * ta * _chi(tau) - height[active]
            dfdt = vya * np.exp(-tau) - ga * ta * ex  # vertical velocity
            step = np.where(dfdt != 0.0, f / dfdt, 0.0)
            t[active] = ta - step
            # Stop once the step is at rounding level.
            keep = np.abs(step) > 4.0 * np.finfo(np.float64).eps * np.abs(ta)
            active = active[keep]

        x = vx * t * _ex(beta * t)
    return (np.where(valid, x, np.nan),)


# ---------------------------------------------------------------------------
# Release speed for a target (fixed angle).
# ---------------------------------------------------------------------------


def _landing_q(s: np.ndarray) -> np.ndarray:
    """Solve ``q^2 chi(s q) = 1/2`` for ``q = tau / s`` (``s >= 0``).

    This is the closed form ``tau = 1 + C + W0(-exp(-(1 + C)))`` with
    ``C = s^2/2``, evaluated without the cancellation of ``1 + W0`` near the
    branch point (see the module docstring).
    """
    series = _horner(_Q_SERIES, s)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        # Large-C start from tau = 1 + C + W0(z), z = -exp(-(1 + C)) -> 0, with
        # W0(z) ~ z - z^2 + 3/2 z^3 (relative error < 3e-6 for s >= 2.2; the
        # series is better than that below 2.2).
        c = 0.5 * s * s
        z = -np.exp(-(1.0 + c))
        tau_big = 1.0 + c + z * (1.0 + z * (-1.0 + 1.5 * z))
        q = np.where(s < _Q_GUESS_SWITCH, series, tau_big / s)

        # Halley on F(q) = (tau - 1 + exp(-tau)) / s^2 - 1/2 with tau = s q:
        # F' = (1 - exp(-tau)) / s, F'' = exp(-tau).  Here tau > 0.5, so the
        # direct form of F is accurate.
        inv_s2 = 1.0 / (s * s)
        for _ in range(_HALLEY_STEPS):
            tau = s * q
            em = np.expm1(-tau)  # exp(-tau) - 1
            f = (tau + em) * inv_s2 - 0.5
            df = -em / s
            d2f = 1.0 + em
            newton = f / df
            q = q - newton / (1.0 - 0.5 * newton * d2f / df)
    return np.where(s <= _Q_SERIES_MAX, series, q)


def release_speed_with_reason(
    distance, height, mass, k, angle, g=GRAVITY, method="closed_form"
):
    """Release speed that lands the object on a target, and why it may not.

    Parameters
    ----------
    distance : array_like
        Horizontal distance to the target [m], > 0.
    height : array_like
        Target height relative to the release point [m] (negative = below).
    mass : array_like
        Object mass [kg], > 0.
    k : array_like
        Air-resistance coefficient [N s/m], >= 0.
    angle : array_like
        Release elevation angle [rad], in (0, pi/2).
    g : array_like, optional
        Gravitational acceleration [m/s^2], > 0.
    method : {"closed_form", "lm"}
        ``"closed_form"`` (default): the vectorised Lambert-W closed form.
        ``"lm"``: the paper's approach, Levenberg-Marquardt on Eqs. 5-6 for
        ``(v, t)``, one ``scipy.optimize.least_squares`` call per element
        (slow; kept for comparison).

    Returns
    -------
    speed : ndarray or numpy scalar
        Release speed [m/s] reaching ``(distance, height)`` on the descending
        branch; NaN where none does.
    reason : ndarray or numpy scalar of int8
        A :class:`NoSolution` code per element (``OK`` where speed is finite).
    """
    if method == "lm":
        return _release_speed_lm(distance, height, mass, k, angle, g)
    if method != "closed_form":
        raise ValueError(f"unknown method {method!r}; use 'closed_form' or 'lm'")

    return _blockwise(_release_speed_kernel, distance, height, mass, k, angle, g)


def _release_speed_kernel(distance, height, mass, k, angle, g):
    """Elementwise body of :func:`release_speed_with_reason` (closed form)."""
    valid = _valid_target(distance, height, mass, angle, g) & np.isfinite(k) & (k >= 0.0)
    reason = _reason_from_valid(valid)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        cos_a = np.cos(angle)
        rise = distance * (np.sin(angle) / cos_a)  # x tan(a): the release line
        drop = rise - height  # A > 0: target below the release line
        reason = _flag(reason, ~(drop > 0.0), NoSolution.TARGET_ABOVE_RELEASE_LINE)

        t_ideal = np.sqrt(2.0 * drop / g)  # drag-free flight time
        s = (k / mass) * t_ideal  # s = sqrt(2 C)
        q = _landing_q(s)
        t = q * t_ideal  # flight time with drag
        tau = s * q
        speed = distance / (cos_a * t * _ex(tau))
        # k = 0 is the ideal projectile, in its own closed form (the drag-free speed the
        # cell has always used, bit for bit); drag never asks for less, not even by an ulp.
        ideal = distance / cos_a * np.sqrt(g / (2.0 * (distance * np.tan(angle) - height)))
        speed = np.where(k == 0.0, ideal, np.maximum(speed, ideal))

        # Descending branch: vertical velocity <= 0 at the target.
        descending = t * _sinhc(0.5 * tau) >= np.sqrt(rise / g)
    reason = _flag(reason, ~(np.isfinite(speed) & (speed > 0.0)), NoSolution.INVALID_INPUT)
    reason = _flag(reason, ~descending, NoSolution.ASCENDING_BRANCH)
    speed = np.where(reason == NoSolution.OK, speed, np.nan)
    return speed, reason


def release_speed(distance, height, mass, k, angle, g=GRAVITY, method="closed_form"):
    """Release speed [m/s] reaching ``(distance, height)`` on the descending branch.

    Same parameters as :func:`release_speed_with_reason`; returns only the
    speed (NaN where no speed reaches the target at this angle).

    Examples
    --------
    >>> round(float(release_speed(1.0, 0.0, 0.1, 0.0, np.pi / 4)), 12)  # sqrt(g x)
    3.132091952673
    """
    return release_speed_with_reason(distance, height, mass, k, angle, g, method)[0]


def _valid_target(distance, height, mass, angle, g) -> np.ndarray:
    """Elementwise domain check shared by the target-based solvers."""
    return (
        _finite(distance, height, mass, angle, g)
        & (distance > 0.0)
        & (mass > 0.0)
        & (angle > 0.0)
        & (angle < 0.5 * np.pi)
        & (g > 0.0)
    )


def _reason_from_valid(valid: np.ndarray) -> np.ndarray:
    """``OK`` where valid, ``INVALID_INPUT`` elsewhere (int8 codes)."""
    return np.where(valid, np.int8(NoSolution.OK), np.int8(NoSolution.INVALID_INPUT))


def _flag(reason: np.ndarray, condition: np.ndarray, code: NoSolution) -> np.ndarray:
    """Set ``code`` where ``condition`` holds and no earlier reason was set."""
    return np.where((reason == NoSolution.OK) & condition, np.int8(code), reason)


def _release_speed_lm(distance, height, mass, k, angle, g):
    """Paper-style solve: Levenberg-Marquardt for (v, t) per element."""
    distance, height, mass, k, angle, g = _as_float_arrays(distance, height, mass, k, angle, g)
    valid = _valid_target(distance, height, mass, angle, g) & np.isfinite(k) & (k >= 0.0)
    reason = _reason_from_valid(valid)
    with np.errstate(invalid="ignore"):
        above = ~(distance * np.tan(angle) - height > 0.0)
    reason = _flag(reason, above, NoSolution.TARGET_ABOVE_RELEASE_LINE)
    speed = np.full(distance.shape, np.nan)

    for idx in np.ndindex(reason.shape):
        if reason[idx] != NoSolution.OK:
            continue
        x, h, m, kk, a, gg = (float(arr[idx]) for arr in (distance, height, mass, k, angle, g))
        ca, sa = np.cos(a), np.sin(a)

        def residual(p):
            v, t = p
            px, py = trajectory(t, v, a, m, kk, gg)
            return [px - x, py - h]

        def jacobian(p):
            v, t = p
            tau = kk / m * t
            t_eff = t * float(_ex(np.float64(tau)))
            decay = np.exp(-tau)
            # d(x, y)/dv and d(x, y)/dt (the latter is the velocity).
            return [[ca * t_eff, v * ca * decay], [sa * t_eff, v * sa * decay - gg * t_eff]]

        # Start from the drag-free solution (the paper's reference).
        t0 = np.sqrt(2.0 * (x * np.tan(a) - h) / gg)
        v0 = x / (ca * t0)
        sol = scipy.optimize.least_squares(
            residual, [v0, t0], jac=jacobian, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15
        )
        v, t = sol.x
        converged = sol.status > 0 and np.max(np.abs(sol.fun)) <= 1e-9 * max(1.0, x) and t > 0
        if not converged:
            reason[idx] = NoSolution.NOT_CONVERGED
            continue
        vy_end = v * sa * np.exp(-kk / m * t) - gg * t * float(_ex(np.float64(kk / m * t)))
        if vy_end > 0.0:
            reason[idx] = NoSolution.ASCENDING_BRANCH
            continue
        speed[idx] = v
    return _scalar_if_0d(speed), _scalar_if_0d(reason)


# ---------------------------------------------------------------------------
# Drag coefficient that explains an observed throw.
# ---------------------------------------------------------------------------


def _psi_tilde(tau: np.ndarray) -> np.ndarray:
    """``(tau - E) / E^2`` with ``E = 1 - exp(-tau)``; 1/2 at ``tau = 0``.

    Convex and increasing from 1/2 (``tau = 0``) to ``~tau - 1`` (large tau).
    Written as ``chi / ex^2`` so that it is accurate for small ``tau``.
    """
    ex = _ex(tau)
    return _chi(tau) / (ex * ex)


def drag_coefficient_with_reason(speed, distance, height, mass, angle, g=GRAVITY):
    """Air-resistance coefficient that explains an observed throw, and why not.

    The object was released at ``speed`` and ``angle`` and passed (landed at)
    horizontal ``distance`` and relative ``height`` after its apex.

    Parameters
    ----------
    speed : array_like
        Release speed [m/s], > 0.
    distance : array_like
        Observed horizontal distance [m], > 0.
    height : array_like
        Observed height relative to the release point [m].
    mass : array_like
        Object mass [kg], > 0.
    angle : array_like
        Release elevation angle [rad], in (0, pi/2).
    g : array_like, optional
        Gravitational acceleration [m/s^2], > 0.

    Returns
    -------
    k : ndarray or numpy scalar
        The unique ``k >= 0`` [N s/m]; NaN where no finite ``k >= 0`` works.
    reason : ndarray or numpy scalar of int8
        :class:`NoSolution` codes (``FARTHER_THAN_DRAG_FREE`` where the point
        lies above the drag-free parabola of this speed).

    Notes
    -----
    Eq. 5 fixes ``t_eff = x / (v cos a)``, and Eq. 6 at that point reads
    ``psi(tau) = (x tan(a) - h) / (g t_eff^2)`` with ``psi`` as in
    :func:`_psi_tilde` and ``tau = k t / m``.  ``psi`` is convex and
    increasing, so Newton's method from a start right of the root converges
    monotonically (a fixed number of steps); ``k = m (1 - exp(-tau)) / t_eff``.
    """
    return _blockwise(_drag_kernel, speed, distance, height, mass, angle, g)


def _drag_kernel(speed, distance, height, mass, angle, g):
    """Elementwise body of :func:`drag_coefficient_with_reason`."""
    valid = _valid_target(distance, height, mass, angle, g) & np.isfinite(speed) & (speed > 0.0)
    reason = _reason_from_valid(valid)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        cos_a = np.cos(angle)
        rise = distance * (np.sin(angle) / cos_a)
        drop = rise - height
        t_eff = distance / (speed * cos_a)
        psi_target = drop / (g * t_eff * t_eff)
        # excess > 0 <=> the point lies below the drag-free parabola of this
        # speed.  A throw reproduced from k = 0 lands on that parabola only up
        # to rounding of the inputs, so a few ulp below zero still mean k = 0.
        excess = psi_target - 0.5
        excess = np.where(excess >= -_DRAG_FREE_TOL, np.maximum(excess, 0.0), excess)

        reason = _flag(reason, ~(drop > 0.0), NoSolution.TARGET_ABOVE_RELEASE_LINE)
        reason = _flag(reason, ~(excess >= 0.0), NoSolution.FARTHER_THAN_DRAG_FREE)

        # Start right of the root: psi(3 u) >= 1/2 + u by convexity (slope 1/3
        # at 0), and psi(u + 3/2) >= u + 1/2 because psi(tau) >= tau - 1.
        u = np.where(reason == NoSolution.OK, excess, 0.0)
        tau = np.minimum(3.0 * u, u + 1.5)
        for _ in range(_DRAG_NEWTON_STEPS):
            em = np.expm1(-tau)
            psi = _psi_tilde(tau)
            # d psi / d tau = (1 - 2 psi exp(-tau)) / E; series for tiny tau,
            # where that form cancels.
            slope = np.where(
                tau < 1e-4, 1.0 / 3.0 + tau / 6.0, (1.0 - 2.0 * psi * (1.0 + em)) / (-em)
            )
            tau = np.maximum(tau - (psi - 0.5 - u) / slope, 0.0)

        beta = -np.expm1(-tau) / t_eff
        k = mass * beta
        # Descending check with t = t_eff / ex(tau) the actual flight time.
        t = t_eff / _ex(tau)
        descending = t * _sinhc(0.5 * tau) >= np.sqrt(rise / g)
    reason = _flag(reason, ~np.isfinite(k), NoSolution.INVALID_INPUT)
    reason = _flag(reason, ~descending, NoSolution.ASCENDING_BRANCH)
    k = np.where(reason == NoSolution.OK, k, np.nan)
    return k, reason


def drag_coefficient(speed, distance, height, mass, angle, g=GRAVITY):
    """Air-resistance coefficient k [N s/m] explaining an observed throw.

    Same parameters as :func:`drag_coefficient_with_reason`; returns only
    ``k`` (NaN where no finite ``k >= 0`` explains the throw).
    """
    return drag_coefficient_with_reason(speed, distance, height, mass, angle, g)[0]
