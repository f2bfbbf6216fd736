"""The held object's own release: PE-AD's inputs moved from the tool point to the object's centre.

The throw primitive releases the tool point r at speed ||v|| along the throw line u (elevation
alpha). An object held off its centre leaves from r + o with velocity ||v|| (u + w), where o and
w come from the robot's kinematics (the gripper turns during the throw; the cell's
`release_lever`), both in the throw frame (forward, left, up). In the vertical plane of the
throw that is a projectile from a point o_f ahead and o_z above r, at elevation alpha' and
speed ||v|| f, so the speed that carries the object's centre to the target is PE-AD's speed for
(distance - o_f, height - o_z, alpha') divided by f, and a throw's labels (k-bar, hindsight
speed; `cgtl_lr.rollout.hindsight`) are PE-AD's from there too.
"""

from __future__ import annotations

import numpy as np

MAX_LEVER = 0.10  # m: a larger offset is not an object held in the fingers (a bad measurement)


def known_lever(lever_offset, lever_velocity) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(offset, velocity, known): the levers (..., 3) with the unknown ones (NaN, or longer
    than `MAX_LEVER`) set to zero, and where they were known (...)."""
    o, w = np.asarray(lever_offset, float), np.asarray(lever_velocity, float)
    with np.errstate(invalid="ignore"):
        known = np.isfinite(o).all(-1) & np.isfinite(w).all(-1) & (np.linalg.norm(o, axis=-1) <= MAX_LEVER)
    return np.where(known[..., None], o, 0.0), np.where(known[..., None], w, 0.0), known


def held_release(distance, height, elevation, lever_offset, lever_velocity):
    """(distance, height, elevation, speed factor f) of the held object's centre for a throw
    whose tool point releases at `distance` / `height` from the target with elevation
    `elevation` [rad]: the object's release speed is f times the tool's. Unchanged (f = 1)
    where the lever is unknown (NaN) or longer than `MAX_LEVER`. Arrays broadcast (levers
    (..., 3)); scalars in, floats out."""
    o, w, _ = known_lever(lever_offset, lever_velocity)
    elevation = np.asarray(elevation, float)
    forward, up = np.cos(elevation) + w[..., 0], np.sin(elevation) + w[..., 2]
    out = (np.asarray(distance, float) - o[..., 0], np.asarray(height, float) - o[..., 2],
           np.arctan2(up, forward), np.hypot(forward, up))
    if np.ndim(distance) == 0 and o.ndim == 1:
        return tuple(float(x) for x in out)
    return out
