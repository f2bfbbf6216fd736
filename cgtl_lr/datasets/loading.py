"""Load grasp-throw attempts from a LeRobotDataset into memory for training.

Learners need a few features of many frames, again and again. Going through
`LeRobotDataset.__getitem__` would decode every video stream of every frame each time; this
reads the parquet columns once and decodes only the requested video streams, one episode at a
time, with lerobot's own video decoder, into compact arrays (uint8 colour, float16 depth).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cgtl_lr.datasets import schema as S


@dataclass
class Attempts:
    """Columns of the selected frames, in dataset order (`index` holds their global indices)."""

    index: np.ndarray
    columns: dict[str, np.ndarray]
    images: dict[str, np.ndarray]  # key -> (N, H, W, C) uint8 or (N, H, W) float16 / uint16

    def __len__(self) -> int:
        return len(self.index)

    def column(self, key: str) -> np.ndarray:
        return self.columns[key]

    def frame(self, row: int) -> dict:
        """Row `row` as a frame (feature key -> value, images decoded), as the recorder wrote it."""
        out = {k: v[row] for k, v in self.columns.items()}
        out.update({k: v[row] for k, v in self.images.items()})
        return out

    def subset(self, rows: np.ndarray) -> "Attempts":
        return Attempts(self.index[rows], {k: v[rows] for k, v in self.columns.items()},
                        {k: v[rows] for k, v in self.images.items()})


def _stack(values) -> np.ndarray:
    first = values[0]
    if isinstance(first, np.ndarray) and first.dtype == object:
        return np.stack([np.stack(v) for v in values])
    if isinstance(first, (list, np.ndarray)):
        return np.stack([np.asarray(v) for v in values])
    return np.asarray(values)


def recorded_features(root: str | Path) -> set[str]:
    """The feature keys a dataset was recorded with (meta/info.json)."""
    import json

    return set(json.loads((Path(root) / "meta" / "info.json").read_text())["features"])


def read_columns(root: Path, keys: list[str]) -> dict[str, np.ndarray]:
    """Parquet columns of every frame, sorted by the global frame index."""
    import pandas as pd
    import pyarrow.parquet as pq

    wanted = sorted(set(keys) | {"index", "episode_index", "frame_index", "timestamp"})
    frames = []
    for f in sorted((Path(root) / "data").glob("chunk-*/file-*.parquet")):
        available = set(pq.read_schema(f).names)
        missing = [k for k in wanted if k not in available]
        if missing:
            raise KeyError(f"{f}: missing features {missing} (run cgtl-dataset validate)")
        frames.append(pd.read_parquet(f, columns=wanted))
    data = pd.concat(frames, ignore_index=True).sort_values("index").reset_index(drop=True)
    return {k: _stack(data[k].to_list()) for k in wanted}


def _episode_video_table(root: Path):
    import pandas as pd

    files = sorted((Path(root) / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True).set_index("episode_index")


def decode_frames(root: Path, key: str, episode_index: np.ndarray, timestamp: np.ndarray,
                  is_depth: bool) -> np.ndarray:
    """Frames of video feature `key` at the given (episode, timestamp) pairs."""
    import json

    from lerobot.datasets.video_utils import decode_video_frames

    root = Path(root)
    info = json.loads((root / "meta" / "info.json").read_text())
    episodes = _episode_video_table(root)
    out: list = [None] * len(episode_index)
    for ep in np.unique(episode_index):
        rows = np.nonzero(episode_index == ep)[0]
        meta = episodes.loc[int(ep)]
        path = root / info["video_path"].format(
            video_key=key, chunk_index=int(meta[f"videos/{key}/chunk_index"]),
            file_index=int(meta[f"videos/{key}/file_index"]))
        shift = float(meta[f"videos/{key}/from_timestamp"])
        stamps = [float(timestamp[r]) + shift for r in rows]
        frames = decode_video_frames(path, stamps, 1e-4, backend="pyav", return_uint8=not is_depth,
                                     is_depth=is_depth)
        frames = frames.numpy()  # (n, C, H, W): uint8 RGB, or raw 12-bit codes for depth
        for r, frame in zip(rows, frames):
            out[r] = frame
    return np.stack(out)


def load_attempts(root: str | Path, columns: list[str], videos: list[str] = (),
                  images: list[str] = (), where=None) -> Attempts:
    """Selected frames (`where(columns) -> bool mask`) with their columns and decoded images.

    Colour videos come back as (N, H, W, 3) uint8, the depth heightmap as (N, H, W) float16
    metres, PNG image features (the grasp mask) as (N, H, W) uint16.
    """
    root = Path(root)
    cols = read_columns(root, list(columns))
    keep = np.ones(len(cols["index"]), bool) if where is None else np.asarray(where(cols), bool)
    rows = np.nonzero(keep)[0]
    cols = {k: v[rows] for k, v in cols.items()}
    decoded: dict[str, np.ndarray] = {}
    for key in videos:
        is_depth = key == S.DEPTH
        frames = decode_frames(root, key, cols["episode_index"], cols["timestamp"], is_depth)
        if is_depth:
            decoded[key] = _depth_metres(root, key, frames).astype(np.float16)
        else:
            decoded[key] = np.ascontiguousarray(np.moveaxis(frames, 1, -1)).astype(np.uint8)
    for key in images:
        decoded[key] = _png_images(root, key, cols["index"])
    return Attempts(cols["index"], cols, decoded)


def _depth_metres(root: Path, key: str, codes: np.ndarray) -> np.ndarray:
    """Decoded 12-bit depth codes back to metres, with the quantiser recorded in info.json."""
    import json

    from lerobot.datasets.depth_utils import dequantize_depth

    info = json.loads((Path(root) / "meta" / "info.json").read_text())["features"][key]["info"]
    metres = dequantize_depth(
        codes, depth_min=info["video.depth_min"], depth_max=info["video.depth_max"],
        shift=info["video.shift"], use_log=info["video.use_log"], output_unit="m",
        output_tensor=False)
    return np.asarray(metres).reshape(codes.shape[0], codes.shape[-2], codes.shape[-1])


def _png_images(root: Path, key: str, index: np.ndarray) -> np.ndarray:
    """A PNG image feature (stored in the parquet data) for the given global frame indices."""
    import io

    import pandas as pd
    import pyarrow.parquet as pq
    from PIL import Image

    wanted = set(int(i) for i in index)
    found: dict[int, np.ndarray] = {}
    for f in sorted((Path(root) / "data").glob("chunk-*/file-*.parquet")):
        if key not in pq.read_schema(f).names:
            raise KeyError(f"{f}: no feature {key}")
        data = pd.read_parquet(f, columns=["index", key])
        for i, cell in zip(data["index"], data[key]):
            if int(i) in wanted:
                found[int(i)] = np.asarray(Image.open(io.BytesIO(cell["bytes"])))
    return np.stack([found[int(i)] for i in index])
