"""Gymnasium environment `cgtl_lr/GraspThrow-v0`: one grasp-throw attempt is two steps.

Step 1 takes a grasp g = (u, phi) and returns the measured mass and wrench. If the grasp held
something, step 2 takes the release speed ||v|| and throws toward the target compartment.
A failed grasp keeps the phase at "grasp". An episode is one bin session: it terminates
when the bin is empty and is truncated after `max_attempts` attempts.

Rewards are the plain outcomes (1 for a successful grasp on a grasp step, 1 for a throw into
the target compartment on a throw step); the learning agents shape their own (paper Eqs. 14,
15). `info` holds plain values only (numbers, flags, arrays; None where a value does not
exist, e.g. the landing error of a throw the box camera did not find), with the simulator's
ground truth under `info["truth"]`; the full results of the last grasp and throw are
`env.unwrapped.last_grasp` / `last_throw` (`GraspResult` / `ThrowResult`). An attempt whose
physics diverged truncates the episode (`info["invalid"]`): the bin session cannot go on,
through no fault of the agent.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.objects import ObjectSpec
from cgtl_lr.sim.simulator import (GraspResult, GraspThrowSimulator, InvalidAction, SimulationUnstable,
                                   ThrowResult)

GRASP_PHASE, THROW_PHASE = 0, 1


def plain(value):
    """`value` with every non-finite float (and array holding one) as None, copied: info values
    compare equal across same-seed runs (Gymnasium's determinism check) and are never shared."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return None if (value.dtype.kind == "f" and not np.isfinite(value).all()) else value.copy()
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


class GraspThrowEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, scene: SceneConfig | None = None, objects: list[ObjectSpec] | None = None,
                 max_attempts: int = 30, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.scene = scene or SceneConfig()
        self.sim = GraspThrowSimulator(self.scene, objects)
        self.max_attempts = max_attempts
        self.render_mode = render_mode
        size = self.scene.camera.heightmap_size
        n_comp = self.scene.box.rows * self.scene.box.columns
        self.observation_space = spaces.Dict({
            "color": spaces.Box(0, 255, (size, size, 3), np.uint8),
            "depth": spaces.Box(0.0, np.inf, (size, size, 1), np.float32),
            "target": spaces.Box(-np.inf, np.inf, (3,), np.float32),
            "target_compartment": spaces.Discrete(n_comp),
            "phase": spaces.Discrete(2),
            "mass": spaces.Box(-np.inf, np.inf, (1,), np.float32),
            "wrench": spaces.Box(-np.inf, np.inf, (6,), np.float32),
        })
        self.action_space = spaces.Dict({
            "grasp_pixel": spaces.MultiDiscrete([size, size]),
            "rotation": spaces.Discrete(self.scene.grasp.rotations),
            "speed": spaces.Box(0.0, self.scene.throw.max_speed, (1,), np.float32),
        })
        self._phase = GRASP_PHASE
        self._attempts = 0
        self._target_compartment = 0
        self._heightmap = None
        self.last_grasp: GraspResult | None = None  # the last step's full results
        self.last_throw: ThrowResult | None = None

    # ------------------------------------------------------------------ helpers
    def _pick_target(self) -> None:
        self._target_compartment = int(self.np_random.integers(self.sim.cell.box.num_compartments))

    @property
    def target(self) -> np.ndarray:
        return self.sim.compartment_target(self._target_compartment)

    @property
    def target_compartment(self) -> int:
        return self._target_compartment

    def throw_geometry(self, target=None) -> dict:
        """p0, alpha, release point and distance/height to `target` (default: the current one)."""
        return self.sim.throw_geometry(self.target if target is None else target)

    def _observation(self) -> dict[str, Any]:
        hm = self._heightmap
        holding = self._phase == THROW_PHASE and self.last_grasp is not None
        mass = self.last_grasp.mass if holding else 0.0
        wrench = self.last_grasp.wrench if holding else np.zeros(6)
        return {  # fresh arrays every call: callers keep what they are given
            "color": hm.color.copy(),
            "depth": hm.height[..., None].astype(np.float32),
            "target": self.target.astype(np.float32),
            "target_compartment": self._target_compartment,
            "phase": self._phase,
            "mass": np.array([mass], np.float32),
            "wrench": np.asarray(wrench, np.float32),
        }

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # One seed drives both the scene (object draw, drop poses, sensor noise) and targets.
        scene_seed = int(self.np_random.integers(2**31 - 1))
        self.sim.reset(seed=scene_seed, objects=(options or {}).get("objects"))
        self._phase = GRASP_PHASE
        self._attempts = 0
        self.last_grasp = self.last_throw = None
        self._pick_target()
        self._heightmap = self.sim.observe()
        return self._observation(), {"objects": [o.name for o in self.sim.cell.objects],
                                     "target_compartment": self._target_compartment}

    def step(self, action: dict):
        if not isinstance(action, dict):
            raise InvalidAction(f"action: expected a dict with grasp_pixel, rotation, speed, got {type(action).__name__}")
        info: dict[str, Any] = {"phase": self._phase, "invalid": False}
        try:
            if self._phase == GRASP_PHASE:
                reward = self._grasp_step(action, info)
            else:
                reward = self._throw_step(action, info)
        except SimulationUnstable as exc:
            # Physics diverged: this attempt counts as neither a success nor a failure, and
            # the session cannot go on (a truncation, not a terminal state of the task).
            info.update(invalid=True, reason=str(exc))
            self._phase = GRASP_PHASE
            return self._observation(), 0.0, False, True, info
        terminated = self._phase == GRASP_PHASE and self.sim.bin_empty
        truncated = (not terminated) and self._phase == GRASP_PHASE and self._attempts >= self.max_attempts
        info["attempts"] = self._attempts
        return self._observation(), reward, terminated, truncated, info

    def _grasp_step(self, action: dict, info: dict) -> float:
        if "grasp_pixel" not in action or "rotation" not in action:
            raise InvalidAction("action: a grasp step needs 'grasp_pixel' (u, v) and 'rotation'")
        self.last_grasp = self.last_throw = None
        result = self.sim.grasp(action["grasp_pixel"], action["rotation"])  # validates first
        self.last_grasp = result
        info.update(grasp_success=bool(result.success), mass=float(result.mass),
                    truth=plain(result.truth))
        if result.success:
            self._phase = THROW_PHASE
        else:
            self._attempts += 1
            self._heightmap = result.heightmap_after
        return float(result.success)

    def _throw_step(self, action: dict, info: dict) -> float:
        if "speed" not in action:
            raise InvalidAction("action: a throw step needs 'speed' (release speed in m/s)")
        speed = np.asarray(action["speed"], dtype=float).reshape(-1)
        if speed.size != 1:
            raise InvalidAction(f"speed: expected one release speed in m/s, got {action['speed']!r}")
        result = self.sim.throw(self.target, speed[0], self._target_compartment)
        self.last_throw = result
        info.update(throw_success=bool(result.success), overspeed=bool(result.overspeed),
                    landing_error=plain(float(result.landing_error)), truth=plain(result.truth))
        self._attempts += 1
        self._phase = GRASP_PHASE
        self._heightmap = self.sim.observe()
        self._pick_target()
        return float(result.success)

    def render(self):
        if self.render_mode == "rgb_array":
            return self.sim.side_view()
        return None

    def close(self):
        if self.sim.renderer is not None:
            self.sim.renderer.close()
            self.sim.renderer = None
