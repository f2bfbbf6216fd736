"""A numerical reference for PE-AD: the equations of motion with linear drag, integrated.

    m a = -m g e_z - k v

The closed forms of `cgtl_lr.physics.pead` are checked against this integration (tests and
benchmarks/bench_pead.py); it is independent of them (scipy's DOP853, rtol 1e-12).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from cgtl_lr.physics.pead import GRAVITY


def integrated_landing_distance(speed: float, angle: float, height: float, mass: float, k: float,
                                g: float = GRAVITY) -> float:
    """Horizontal distance at which a throw released at (0, 0) crosses `height` descending.

    Integrates to the apex first, then from the apex to the crossing of `height`: the height
    decreases monotonically there, so the crossing on the descending branch cannot be stepped
    over. NaN if `height` is above the apex.
    """
    beta = k / mass

    def rhs(_t, s):
        return [s[2], s[3], -beta * s[2], -g - beta * s[3]]

    def apex(_t, s):
        return s[3]

    def cross(_t, s):
        return s[1] - height

    apex.terminal, apex.direction = True, -1
    cross.terminal, cross.direction = True, -1
    opts = dict(method="DOP853", rtol=1e-12, atol=1e-14, max_step=0.02)
    state = [0.0, 0.0, speed * np.cos(angle), speed * np.sin(angle)]
    t_start = 0.0
    if state[3] > 0.0:  # thrown upwards: integrate to the apex first
        up = solve_ivp(rhs, (0.0, 100.0), state, events=apex, **opts)
        t_start, state = up.t_events[0][0], up.y_events[0][0]
    if state[1] < height:
        return float("nan")
    down = solve_ivp(rhs, (t_start, t_start + 200.0), state, events=cross, **opts)
    return float(down.y_events[0][0][0]) if down.t_events[0].size else float("nan")
