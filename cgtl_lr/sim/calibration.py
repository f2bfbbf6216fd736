"""Drag calibration: the linear coefficient k that PE-AD needs to explain a simulated throw.

The cell's drag law is not linear (F = -(k_lin + k_quad |v|) v), so each object's effective
linear k depends on the throw. This fits it the way the paper labels real throws (Eq. 5-6
solved for k), but from the simulator's exact free flight: the object's centre of mass at
release and at its first contact after the release.
"""

from __future__ import annotations

import numpy as np

from cgtl_lr.physics import drag_coefficient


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
