"""Crash safety for a recording: finished episodes survive a SIGKILL at any moment.

LeRobot's writer keeps its parquet files open between episodes and only makes them whole in
`finalize()`, and reopening a dataset (`LeRobotDataset.resume`) costs seconds, so closing and
reopening after every episode would dominate a recording. Instead each finished episode is
also written, atomically, to a journal beside the dataset; every `checkpoint_every` episodes
the dataset is finalized and the journal emptied. After a crash the dataset is restored to
its last checkpoint (files written since are removed, `meta/` comes back from the journal's
copy) and the journaled episodes are replayed into it through lerobot's API.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np


class Journal:
    """Lives beside the dataset (`.<name>.journal/`), never inside it: LeRobot creates the
    dataset's root itself, and a journal inside would travel with `push_to_hub`."""

    def __init__(self, dataset_root: Path):
        self.root = Path(dataset_root)
        self.path = self.root.parent / f".{self.root.name}.journal"

    # ----------------------------------------------------------------- state
    def exists(self) -> bool:
        return (self.path / "state.json").exists()

    def state(self) -> dict:
        return json.loads((self.path / "state.json").read_text())

    def begin(self, base_episodes: int) -> None:
        """Start a journal at a checkpoint: the dataset on disk holds `base_episodes`."""
        self.remove()
        self.path.mkdir(parents=True)
        manifest = []
        if base_episodes > 0:
            manifest = sorted(str(p.relative_to(self.root)) for p in self.root.rglob("*")
                              if p.is_file())
            shutil.copytree(self.root / "meta", self.path / "meta_backup")
        _atomic_write(self.path / "state.json",
                      json.dumps({"base_episodes": base_episodes, "manifest": manifest}).encode())

    def remove(self) -> None:
        if self.path.exists():
            shutil.rmtree(self.path)

    # -------------------------------------------------------------- episodes
    def write_episode(self, index: int, frames: list[dict]) -> None:
        arrays = {key: np.stack([f[key] for f in frames]) for key in frames[0] if key != "task"}
        arrays["task"] = np.array([f["task"] for f in frames])
        tmp = self.path / f".episode-{index:06d}.tmp.npz"
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, self.path / f"episode-{index:06d}.npz")  # atomic: whole or absent

    def indexed_episode_files(self) -> list[tuple[int, Path]]:
        """(episode index, file) of every journaled episode, in order."""
        return [(int(f.stem.split("-")[1]), f) for f in sorted(self.path.glob("episode-*.npz"))]

    def episode_files(self) -> list[Path]:
        return [f for _, f in self.indexed_episode_files()]

    def episodes(self) -> list[tuple[int, list[dict]]]:
        out = []
        for index, file in self.indexed_episode_files():
            with np.load(file) as data:
                arrays = {k: data[k] for k in data.files}
            n = len(arrays["task"])
            frames = [{k: (str(v[i]) if k == "task" else v[i]) for k, v in arrays.items()}
                      for i in range(n)]
            out.append((index, frames))
        return out

    # -------------------------------------------------------------- recovery
    def restore_checkpoint(self) -> None:
        """Put the dataset back as it was when the journal began."""
        state = self.state()
        if state["base_episodes"] == 0:  # nothing was whole yet: start the dataset afresh
            if self.root.exists():
                shutil.rmtree(self.root)
            return
        keep = set(state["manifest"])
        for p in sorted(self.root.rglob("*"), key=lambda p: len(p.parts), reverse=True):
            rel = str(p.relative_to(self.root))
            if p.is_file() and rel not in keep:
                p.unlink()
            elif p.is_dir() and not any(p.iterdir()):
                p.rmdir()
        shutil.rmtree(self.root / "meta")
        shutil.copytree(self.path / "meta_backup", self.root / "meta")


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
