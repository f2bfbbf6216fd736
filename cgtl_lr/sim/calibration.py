"""Drag calibration: the linear coefficient k that PE-AD needs to explain a simulated throw.

The cell's drag law is not linear (F = -(k_lin + k_quad |v|) v), so each object's effective
linear k depends on the throw. This fits it the way the paper labels real throws (Eq. 5-6
solved for k), but from the simulator's exact free flight: the object's centre of mass at
release and at its first contact after the release.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from cgtl_lr.physics import GRAVITY, drag_coefficient, release_speed
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.throw import throw_geometry


def fitted_linear_k(throw_truth: dict, mass: float) -> float:
    """k [N s/m] of Eqs. 5-6 that carries the released object to its first contact; NaN if
    the throw has no clean free flight (not released, touched by the fingers again after the
    release, or landed nowhere)."""
    release = throw_truth.get("release") or {}
    landing = np.asarray(throw_truth.get("com_at_first_contact", np.full(3, np.nan)), float)
    if "velocity" not in release or release.get("recontact") or not np.all(np.isfinite(landing)):
        return float("nan")
    p0, v = np.asarray(release["position"], float), np.asarray(release["velocity"], float)
    horizontal = np.linalg.norm(v[:2])
    speed = float(np.linalg.norm(v))
    angle = float(np.arctan2(v[2], horizontal))
    direction = v[:2] / horizontal
    distance = float(np.dot(landing[:2] - p0[:2], direction))
    height = float(landing[2] - p0[2])
    return float(drag_coefficient(speed, distance, height, mass, angle))


def calibrated_k(obj, config: SceneConfig | None = None) -> float:
    """An object's own linear k for this cell [N s/m]: the k of Eqs. 5-6 that carries its
    free flight under the true drag law (F = -(k_lin + k_quad |v|) v, no rotation) from the
    release point to the floor of the box's middle, thrown at the drag-free speed toward it.

    The simulator-only reference `true_k` of the scripted policy (the best any k-estimator can
    do for that object); drag off in `config` gives 0.
    """
    config = config or SceneConfig()
    if not config.drag.enabled:
        return 0.0
    key = (obj.name, obj.aero.k_linear, obj.aero.k_quadratic, round(obj.mass, 9),
           config.throw.elevation_deg, tuple(config.box.center), config.box.floor_z,
           tuple(config.box_offset), config.throw.p0_radius, config.throw.p0_height,
           config.throw.release_distance)
    if key not in _CALIBRATED:
        target = np.array([config.box.center[0] + config.box_offset[0],
                           config.box.center[1] + config.box_offset[1], config.box.floor_z])
        geo = throw_geometry(config.throw, target)
        speed = float(release_speed(geo["distance"], geo["height"], 1.0, 0.0, geo["elevation"]))
        distance = _true_drag_distance(speed, geo["elevation"], geo["height"], obj.mass,
                                       obj.aero.k_linear, obj.aero.k_quadratic)
        _CALIBRATED[key] = float(drag_coefficient(speed, distance, geo["height"], obj.mass,
                                                  geo["elevation"]))
    return _CALIBRATED[key]


_CALIBRATED: dict = {}


def _true_drag_distance(speed: float, angle: float, height: float, mass: float, k_lin: float,
                        k_quad: float) -> float:
    """Horizontal distance where a point mass under the cell's drag law descends to `height`."""
    def rhs(_t, s):
        v = np.hypot(s[2], s[3])
        c = (k_lin + k_quad * v) / mass
        return [s[2], s[3], -c * s[2], -GRAVITY - c * s[3]]

    def cross(_t, s):
        return s[1] - height

    cross.terminal, cross.direction = True, -1
    state = [0.0, 0.0, speed * np.cos(angle), speed * np.sin(angle)]
    sol = solve_ivp(rhs, (0.0, 10.0), state, events=cross, rtol=1e-10, atol=1e-12, max_step=0.01)
    return float(sol.y_events[0][0][0]) if sol.t_events[0].size else float("nan")
