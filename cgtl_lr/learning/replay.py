"""Compact replay buffers for the grasp and the throw agent, filled from attempt records.

lerobot's `ReplayBuffer` stores every state tensor as float32, and next states again: a
224 x 224 RGB-D attempt would take about 1.6 MB, 16 GB for 10,000 attempts. These buffers keep
each attempt's observation once (colour uint8, depth uint16 in 0.1 mm: 250 kB), index it from
the transitions that use it as state or next state, and return batches in lerobot's
`BatchTransition` layout, so lerobot's `OnlineOfflineMixer` mixes them as it mixes its own.
"""

from __future__ import annotations

import math

from pathlib import Path

import numpy as np
import torch

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.rewards import RewardConfig, grasp_reward, throw_performance
from cgtl_lr.rollout.attempt import Attempt

DEPTH_UNIT = 1e-4  # m per stored depth level (uint16: 0 - 6.5 m)
# A batch's key for ARE-Net's image features k_u of each state: ARE-Net is frozen inside a CGTL
# policy, so they are computed once an attempt (`AgentBuffers.fill_features`), not every update.
ARE_FEATURES = "are_features"
STORE_FIELDS = ("color", "depth", "target", "mass", "mask")
# complementary_info's key for LTR's k of each throw's object (`TransitionBuffer.object_k`)
OBJECT_K = "object_k"
# complementary_info's key for a frozen G-Net's outputs at each throw's grasp pixel, cut to what
# MTC-Net reads there (`TransitionBuffer.grasp_windows`): computed once a transition, not once a sample
GRASP_WINDOWS = "grasp_windows"


def _store_chunks(store_dir: Path | None) -> list[tuple[Path, int]]:
    """The chunk files of a store (`AgentBuffers.state`), in row order, with their row counts."""
    if store_dir is None or not store_dir.is_dir():
        return []
    chunks = []
    for path in sorted(store_dir.glob("rows-*-*.npz")):
        start, end = (int(x) for x in path.stem.split("-")[1:])
        chunks.append((path, end - start))
    return chunks


class AttemptStore:
    """Observations (before the grasp) of attempts, stored once, grown as needed."""

    def __init__(self, capacity: int, size: int = 224):
        self.capacity = capacity
        self.color = np.zeros((capacity, size, size, 3), np.uint8)
        self.depth = np.zeros((capacity, size, size), np.uint16)
        self.target = np.zeros((capacity, 3), np.float32)
        self.mass = np.zeros(capacity, np.float32)
        self.mask = np.zeros((capacity, size, size), np.bool_)
        # (capacity, C, h, w) ARE-Net k_u once filled, as bfloat16 bits (int16: numpy has no
        # bfloat16): 32 kB an attempt, the precision a bfloat16 decision computes them in
        self.features: np.ndarray | None = None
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

    def tensors(self, rows: np.ndarray, device, keys=None) -> dict[str, torch.Tensor]:
        """The observations of `rows` as batch tensors: all five, or those in `keys`."""
        make = {
            S.COLOR: lambda: torch.from_numpy(self.color[rows]).to(device).permute(0, 3, 1, 2).float().div_(255.0),
            S.DEPTH: lambda: torch.from_numpy(self.depth[rows].astype(np.float32) * DEPTH_UNIT).to(device).unsqueeze(1),
            S.TARGET: lambda: torch.from_numpy(self.target[rows]).to(device),
            S.MASS: lambda: torch.from_numpy(self.mass[rows]).to(device),
            S.GRASP_MASK: lambda: torch.from_numpy(self.mask[rows]).to(device).unsqueeze(1).float(),
        }
        if self.features is not None:
            make[ARE_FEATURES] = lambda: torch.from_numpy(self.features[rows]).view(torch.bfloat16).to(device).float()
        return {k: f() for k, f in make.items() if keys is None or k in keys}

    @property
    def nbytes(self) -> int:
        arrays = (self.color, self.depth, self.target, self.mass, self.mask, self.features)
        return sum(a.nbytes for a in arrays if a is not None)


class TransitionBuffer:
    """(state index, action, reward, next state index, done) rows over an AttemptStore.

    An action is (u, v, channel): the pixel in the attempt record's (column, row) order and
    the Q-map channel. Grasp transitions: channel = the rotation, next state = the next attempt
    of the same bin session. Throw transitions: channel = the compensation bin at the grasp
    pixel, done = True (one decision per throw, gamma_throw = 0 by default). With `channels`, a
    throw transition also carries the reward each channel would have earned (counterfactual
    targets, cgtl_lr.learning.counterfactual; NaN where a throw has none), in the batch's
    complementary_info["counterfactual_reward"] (B, channels). `next_states` False leaves the
    batch's next_state empty: a learner that does not bootstrap (gamma 0) never reads it, and
    building it was half of a batch's cost. `state_keys` (None: all) names the observation
    tensors a batch holds: those the learner reads (a depth-only G-Net reads no colour).
    """

    def __init__(self, store: AttemptStore, capacity: int, seed: int = 0, channels: int = 0):
        self.next_states = True
        self.state_keys: frozenset | None = None
        self.store = store
        self.state = np.zeros(capacity, np.int64)
        self.next_state = np.full(capacity, -1, np.int64)
        self.action = np.zeros((capacity, 3), np.int64)
        self.reward = np.zeros(capacity, np.float32)
        self.done = np.zeros(capacity, np.bool_)
        self.counterfactual = np.full((capacity, channels), np.nan, np.float32) if channels else None
        # LTR's k of the grasped object at each throw [N s/m] (NaN: none), what MTC-Net's drag
        # shortcut reads; batches carry it in complementary_info["object_k"]
        self.object_k = np.full(capacity, np.nan, np.float32)
        # name -> (size, ...) arrays of G-Net's outputs at each transition's pixel, while G-Net
        # does not learn (`fill_grasp_windows`); None: a throw update computes them
        self.grasp_windows: dict[str, np.ndarray] | None = None
        self.size = 0
        self.capacity = capacity
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, state: int, action, reward: float, next_state: int, done: bool,
            counterfactual: np.ndarray | None = None, object_k: float = float("nan")) -> None:
        if self.size >= self.capacity:
            raise OverflowError(f"replay capacity: {self.capacity} transitions are full")
        i = self.size
        self.state[i], self.next_state[i] = state, next_state
        self.action[i] = action
        self.reward[i], self.done[i] = reward, done
        if self.counterfactual is not None:
            self.counterfactual[i] = np.nan if counterfactual is None else counterfactual
        self.object_k[i] = object_k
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
        state = self.store.tensors(self.state[rows], device, self.state_keys)
        has_next = self.next_state[rows] >= 0
        next_rows = np.where(has_next, self.next_state[rows], self.state[rows])
        batch = {
            "state": state,
            "action": torch.from_numpy(self.action[rows]).to(device),
            "reward": torch.from_numpy(self.reward[rows]).to(device),
            "next_state": self.store.tensors(next_rows, device, self.state_keys) if self.next_states else {},
            # A transition without a next attempt ends its session: nothing to bootstrap from.
            "done": torch.from_numpy((self.done[rows] | ~has_next).astype(np.float32)).to(device),
            "truncated": torch.zeros(len(rows), device=device),
        }
        info = {OBJECT_K: torch.from_numpy(self.object_k[rows]).to(device)}
        if self.counterfactual is not None:
            info["counterfactual_reward"] = torch.from_numpy(self.counterfactual[rows]).to(device)
        if self.grasp_windows is not None:
            info[GRASP_WINDOWS] = {k: torch.from_numpy(v[rows]).to(device) for k, v in self.grasp_windows.items()}
        batch["complementary_info"] = info
        return batch

    def fill_grasp_windows(self, windows, chunk: int = 8) -> bool:
        """Store `windows(state, pixels)` (a frozen G-Net's outputs cut to what MTC-Net reads at
        `pixels`, a dict of tensors, or None) for every transition, `chunk` at a time; False
        (and nothing stored) where they cannot be cut. Clear `grasp_windows` before G-Net learns."""
        out: dict[str, np.ndarray] = {}
        for start in range(0, self.size, chunk):
            rows = np.arange(start, min(start + chunk, self.size))
            state = self.store.tensors(self.state[rows], self.device, self.state_keys)
            part = windows(state, torch.from_numpy(self.action[rows, :2]).to(self.device))
            if part is None:
                return False
            for k, v in part.items():
                if k not in out:
                    out[k] = np.zeros((self.size, *v.shape[1:]), v.cpu().numpy().dtype)
                out[k][rows] = v.cpu().numpy()
        self.grasp_windows = out or None
        return bool(out)

    def get_state(self) -> dict:
        return {"rng": self.rng.bit_generator.state}

    def set_state(self, state: dict) -> None:
        self.rng.bit_generator.state = state["rng"]


def q_at(q: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """Q(s, a) from maps q (B, channels, H, W) at actions (B, 3) = (u, v, channel)."""
    b = torch.arange(q.shape[0], device=q.device)
    return q[b, action[:, 2], action[:, 1], action[:, 0]]


class AgentBuffers:
    """An attempt store with its grasp and throw transitions (one per data source)."""

    def __init__(self, capacity: int, size: int, seed: int, device, throw_channels: int = 0):
        self.store = AttemptStore(capacity, size)
        self.grasp = TransitionBuffer(self.store, capacity, seed)
        self.throw = TransitionBuffer(self.store, capacity, seed + 1, channels=throw_channels)
        self.grasp.device = self.throw.device = device
        self.last_grasp_row: int | None = None  # the session's previous grasp transition

    def fill_features(self, features, start: int = 0) -> None:
        """Store `features(color, depth)` (ARE-Net's k_u of one state, a (C, h, w) tensor) for
        rows `start` onwards; a state's features are computed alone, so they are the same
        however the rows were added (a resumed run's as the uninterrupted one's)."""
        s = self.store
        device = self.grasp.device
        for i in range(start, s.size):
            one = s.tensors(np.array([i]), device, {S.COLOR, S.DEPTH})
            k_u = features(one[S.COLOR], one[S.DEPTH])[0].to(torch.bfloat16).cpu().view(torch.int16).numpy()
            if s.features is None:
                s.features = np.zeros((s.capacity, *k_u.shape), np.int16)
            s.features[i] = k_u

    def add_attempt(self, attempt: Attempt, rewards: RewardConfig, *, compensation: int = -1,
                    learn_grasp: bool = True, counterfactual: np.ndarray | None = None,
                    object_k: float = float("nan"), throw_reward: float = float("nan")) -> None:
        """One attempt as transitions with the method's rewards (Eqs. 14-15); `compensation`
        is the throw's Q_t channel (-1: the throw is not one of this method's actions),
        `counterfactual` the reward of every channel (a throw outside the channels still
        teaches them all), `object_k` LTR's k of the thrown object and `throw_reward` the r_t
        that goes into r_g (NaN: the measured one; `RewardConfig.hindsight_throw`)."""
        if not attempt.valid:
            self.last_grasp_row = None
            return
        a = attempt
        i = self.store.add(a.color, a.depth, a.target, a.mass, a.grasp_outcome.mask if a.grasp_success else None)
        if self.last_grasp_row is not None:  # the previous attempt of this session leads here
            self.grasp.set_next_state(self.last_grasp_row, i)
            self.last_grasp_row = None
        r_t = throw_performance(a.landing_error, rewards) if a.thrown else 0.0
        u, v = a.grasp.pixel
        if learn_grasp:
            r_g = grasp_reward(a.grasp_success, throw_reward if math.isfinite(throw_reward) else r_t, rewards)
            self.grasp.add(i, (u, v, a.grasp.rotation), r_g, -1, a.done)
            if not a.done:
                self.last_grasp_row = self.grasp.size - 1
        if a.thrown and (compensation >= 0 or counterfactual is not None):
            channel = compensation if compensation >= 0 else int(np.argmax(counterfactual))
            self.throw.add(i, (u, v, channel), r_t if compensation >= 0 else float(counterfactual[channel]),
                           -1, True, counterfactual, object_k)

    def state(self, store_dir: Path | None = None) -> dict:
        """Everything that restores these buffers' contents exactly. With `store_dir`, the
        stored observations (250 kB an attempt, never changed once added) go there as
        append-only chunk files, only the rows not written before, and the state holds their
        count: a checkpoint after every online session then writes each attempt once, not the
        whole buffer again (which grew to 0.5 GB and seconds a session in an hour's run)."""
        s, g, t = self.store, self.grasp, self.throw
        rows = ("state", "next_state", "action", "reward", "done")
        throw_rows = rows + ("object_k",) + (("counterfactual",) if t.counterfactual is not None else ())
        out = {"grasp": {k: getattr(g, k)[:g.size].copy() for k in rows},
               "throw": {k: getattr(t, k)[:t.size].copy() for k in throw_rows},
               "last_grasp_row": self.last_grasp_row}
        if store_dir is None:
            out["store"] = {k: getattr(s, k)[:s.size].copy() for k in STORE_FIELDS}
            return out
        store_dir.mkdir(parents=True, exist_ok=True)
        start = sum(n for _, n in _store_chunks(store_dir))
        if s.size > start:
            tmp = store_dir / f".rows-{start:07d}.npz"
            np.savez(tmp, **{k: getattr(s, k)[start:s.size] for k in STORE_FIELDS})
            tmp.rename(store_dir / f"rows-{start:07d}-{s.size:07d}.npz")
        out["store_rows"] = s.size
        return out

    def load_state(self, saved: dict, store_dir: Path | None = None) -> None:
        s = self.store
        if "store" in saved:
            for k, v in saved["store"].items():
                getattr(s, k)[:len(v)] = v
            s.size = len(saved["store"]["mass"])
        else:  # chunk files: the rows the checkpoint counts (later ones are from after it)
            n = saved["store_rows"]
            for path, _ in _store_chunks(store_dir):
                start, end = (int(x) for x in path.stem.split("-")[1:])
                if start >= n:
                    path.unlink()
                    continue
                with np.load(path) as chunk:
                    for k in STORE_FIELDS:
                        getattr(s, k)[start:min(end, n)] = chunk[k][:min(end, n) - start]
                if end > n:  # written after the checkpoint too: keep only what it counts
                    path.unlink()
                    np.savez(store_dir / f".rows-{start:07d}.npz", **{k: getattr(s, k)[start:n] for k in STORE_FIELDS})
                    (store_dir / f".rows-{start:07d}.npz").rename(store_dir / f"rows-{start:07d}-{n:07d}.npz")
            s.size = n
        for name in ("grasp", "throw"):
            buf = getattr(self, name)
            for k, v in saved[name].items():
                getattr(buf, k)[:len(v)] = v
            buf.size = len(saved[name]["reward"])
        self.last_grasp_row = saved["last_grasp_row"]
