"""Compact replay buffers for the grasp and the throw agent.

lerobot's `ReplayBuffer` stores every state tensor as float32, and next states again: a
224 x 224 RGB-D attempt would take about 1.6 MB, 16 GB for 10,000 attempts. These buffers keep
each attempt's observation once (colour uint8, depth uint16 in 0.1 mm: 250 kB), index it from
the transitions that use it as state or next state, and return batches in lerobot's
`BatchTransition` layout, so lerobot's `OnlineOfflineMixer` mixes them as it mixes its own.
"""

from __future__ import annotations

import numpy as np
import torch

from cgtl_lr.datasets import schema as S

DEPTH_UNIT = 1e-4  # m per stored depth level (uint16: 0 - 6.5 m)


class AttemptStore:
    """Observations (before the grasp) of attempts, stored once, grown as needed."""

    def __init__(self, capacity: int, size: int = 224):
        self.capacity = capacity
        self.color = np.zeros((capacity, size, size, 3), np.uint8)
        self.depth = np.zeros((capacity, size, size), np.uint16)
        self.target = np.zeros((capacity, 3), np.float32)
        self.mass = np.zeros(capacity, np.float32)
        self.mask = np.zeros((capacity, size, size), np.bool_)
        self.size = 0

    def add(self, color, depth, target, mass=0.0, mask=None) -> int:
        if self.size >= self.capacity:
            raise OverflowError(f"replay capacity: {self.capacity} attempts are full")
        i = self.size
        self.color[i] = color
        self.depth[i] = np.clip(np.round(np.asarray(depth, np.float32).reshape(self.depth.shape[1:])
                                         / DEPTH_UNIT), 0, 65535)
        self.target[i] = target
        self.mass[i] = mass
        if mask is not None:
            self.mask[i] = np.asarray(mask).reshape(self.mask.shape[1:]) > 0
        self.size += 1
        return i

    def tensors(self, rows: np.ndarray, device) -> dict[str, torch.Tensor]:
        return {
            S.COLOR: torch.from_numpy(self.color[rows]).to(device).permute(0, 3, 1, 2).float() / 255.0,
            S.DEPTH: torch.from_numpy(self.depth[rows].astype(np.float32) * DEPTH_UNIT).to(device).unsqueeze(1),
            S.TARGET: torch.from_numpy(self.target[rows]).to(device),
            S.MASS: torch.from_numpy(self.mass[rows]).to(device),
            S.GRASP_MASK: torch.from_numpy(self.mask[rows]).to(device).unsqueeze(1).float(),
        }

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.color, self.depth, self.target, self.mass, self.mask))


class TransitionBuffer:
    """(state index, action, reward, next state index, done) rows over an AttemptStore.

    Grasp transitions: action = (rotation, v, u), next state = the next attempt of the same
    bin session. Throw transitions: action = (compensation index, v, u) with (u, v) the grasp
    pixel, done = True (one decision per throw, gamma_throw = 0 by default).
    """

    def __init__(self, store: AttemptStore, capacity: int, seed: int = 0):
        self.store = store
        self.state = np.zeros(capacity, np.int64)
        self.next_state = np.full(capacity, -1, np.int64)
        self.action = np.zeros((capacity, 3), np.int64)
        self.reward = np.zeros(capacity, np.float32)
        self.done = np.zeros(capacity, np.bool_)
        self.size = 0
        self.capacity = capacity
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, state: int, action, reward: float, next_state: int, done: bool) -> None:
        if self.size >= self.capacity:
            raise OverflowError(f"replay capacity: {self.capacity} transitions are full")
        i = self.size
        self.state[i], self.next_state[i] = state, next_state
        self.action[i] = action
        self.reward[i], self.done[i] = reward, done
        self.size += 1

    def set_next_state(self, row: int, next_state: int) -> None:
        self.next_state[row] = next_state

    def sample(self, batch_size: int, device="cpu") -> dict:
        """A uniform batch in lerobot's BatchTransition layout."""
        if self.size == 0:
            raise RuntimeError("Cannot sample from an empty buffer. Add transitions first.")
        rows = self.rng.integers(0, self.size, size=batch_size)
        return self.batch(rows, device)

    def batch(self, rows: np.ndarray, device="cpu") -> dict:
        state = self.store.tensors(self.state[rows], device)
        has_next = self.next_state[rows] >= 0
        next_rows = np.where(has_next, self.next_state[rows], self.state[rows])
        return {
            "state": state,
            "action": torch.from_numpy(self.action[rows]).to(device),
            "reward": torch.from_numpy(self.reward[rows]).to(device),
            "next_state": self.store.tensors(next_rows, device),
            # A transition without a next attempt ends its session: nothing to bootstrap from.
            "done": torch.from_numpy((self.done[rows] | ~has_next).astype(np.float32)).to(device),
            "truncated": torch.zeros(len(rows), device=device),
        }

    def get_state(self) -> dict:
        return {"rng": self.rng.bit_generator.state}

    def set_state(self, state: dict) -> None:
        self.rng.bit_generator.state = state["rng"]
