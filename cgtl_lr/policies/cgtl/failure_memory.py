"""The failure memory of a greedy grasp policy: grasps that failed in the scene as it still is."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter, minimum_filter

from cgtl_lr.policies.base import GraspDecision


class FailureMemory:
    """Grasps that failed in the scene as it still is: a greedy policy must not try them again.

    A grasp failed when no throw followed it. It stays forbidden (with its neighbours: `radius`
    pixels, `rotations` rotation steps either way; the policy sets both from `no_repeat_radius`
    and `no_repeat_rotations`) while the heightmap around it is about the same; when
    something there moved for real (more than `changed_share` of the window by more than
    `changed_height`, beyond a shift of `shift_px` pixels), it may be tried again. A failed
    grasp often nudges its object by a few millimetres: that alone does not make the same grasp
    worth another try (measured: with a 2 mm / 2 % rule the trained G-IPE grasped 60.7 % on the
    seen split, with 5 mm / 15 % 64.7 %; a knob in a corner, nudged a few pixels by each try, was
    tried at the same grasp again and again until the rule tolerated the shift).
    """

    def __init__(self, radius: int = 4, rotations: int = 1, window: int = 24, changed_height: float = 0.005,
                 changed_share: float = 0.15, shift_px: int = 3):
        self.radius, self.rotations, self.window = radius, rotations, window
        self.changed_height, self.changed_share = changed_height, changed_share
        self.shift_px = shift_px
        self.failed: list[tuple[GraspDecision, np.ndarray]] = []
        self.pending: tuple[GraspDecision, np.ndarray] | None = None

    def clear(self) -> None:
        self.failed, self.pending = [], None

    def tried(self, decision: GraspDecision, depth: np.ndarray) -> None:
        self.pending = (decision, depth)

    def held(self) -> None:
        """The last grasp lifted something (a throw follows)."""
        self.pending = None

    def _window(self, decision: GraspDecision, size: int):
        u, v = decision.pixel
        w = self.window
        return slice(max(0, v - w), min(size, v + w + 1)), slice(max(0, u - w), min(size, u + w + 1))

    def changed(self, before: np.ndarray, now: np.ndarray) -> bool:
        """Whether the scene moved for real between two windows: a pixel changed when no pixel
        within `shift_px` of it before was within `changed_height` of its height now."""
        size = 2 * self.shift_px + 1
        high = maximum_filter(before, size=size, mode="nearest") + self.changed_height
        low = minimum_filter(before, size=size, mode="nearest") - self.changed_height
        return float(np.mean((now > high) | (now < low))) > self.changed_share

    def forbidden(self, depth: np.ndarray, rotations: int) -> list[tuple[int, slice, slice]]:
        """(rotation, rows, columns) blocks the next grasp must avoid in scene `depth`."""
        if self.pending is not None:  # no throw since the last grasp: it failed
            self.failed.append(self.pending)
            self.pending = None
        blocks = []
        size = depth.shape[0]
        self.failed = [(d, before) for d, before in self.failed
                       if not self.changed(before[self._window(d, size)], depth[self._window(d, size)])]
        for d, _ in self.failed:
            u, v = d.pixel
            rows = slice(max(0, v - self.radius), v + self.radius + 1)
            cols = slice(max(0, u - self.radius), u + self.radius + 1)
            blocks += [((d.rotation + k) % rotations, rows, cols)
                       for k in range(-self.rotations, self.rotations + 1)]
        return blocks
