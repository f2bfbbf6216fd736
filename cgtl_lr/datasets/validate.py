"""Check a LeRobotDataset against the grasp-throw contract (datasets/specs/*.yaml).

Works on any dataset folder, a real robot's too: it reads `meta/info.json` and the parquet
data directly (no simulator, no cgtl_lr recording code) and lists every problem it finds,
each with the feature, what the contract expects and what the dataset holds.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cgtl_lr.datasets.schema import DatasetSpec, FeatureSpec, load_spec

VISUAL = ("video", "image")
VIDEO_TOLERANCE_S = 1e-4  # LeRobotDataset's default tolerance_s for a frame's timestamp


@dataclass
class Problem:
    feature: str
    expected: str
    found: str

    def __str__(self) -> str:
        return f"{self.feature}: expected {self.expected}; found {self.found}"


def _unit_matches(spec_unit, found) -> bool:
    want = list(spec_unit) if isinstance(spec_unit, tuple) else spec_unit
    return found == want


def _describe_unit(unit) -> str:
    return ", ".join(unit) if isinstance(unit, (list, tuple)) else str(unit)


def check_feature_declaration(spec: FeatureSpec, declared: dict | None) -> list[Problem]:
    """The feature's entry in meta/info.json against the contract."""
    key = spec.key
    want = f"dtype {spec.dtype}, shape {list(spec.shape)}, unit {_describe_unit(spec.unit)}"
    if declared is None:
        return [Problem(key, want, "missing")] if spec.required else []
    problems = []
    dtype = declared.get("dtype")
    dtype_ok = dtype == spec.dtype or (spec.dtype in VISUAL and dtype in VISUAL)
    if not dtype_ok:
        problems.append(Problem(key, f"dtype {spec.dtype}", f"dtype {dtype}"))
    shape = list(declared.get("shape", []))
    if shape != list(spec.shape):
        if spec.dtype in VISUAL and len(shape) == 3 and shape == [spec.shape[2], spec.shape[0], spec.shape[1]]:
            pass  # channel-first declaration of the same image
        else:
            problems.append(Problem(key, f"shape {list(spec.shape)}", f"shape {shape}"))
    if "unit" not in declared:
        problems.append(Problem(key, f"unit {_describe_unit(spec.unit)} in meta/info.json",
                                "no unit"))
    elif not _unit_matches(spec.unit, declared["unit"]):
        problems.append(Problem(key, f"unit {_describe_unit(spec.unit)}",
                                f"unit {_describe_unit(declared['unit'])}"))
    if spec.depth and not (declared.get("info") or {}).get("is_depth_map"):
        problems.append(Problem(key, "a depth map (info.is_depth_map: true)", "a plain image"))
    return problems


def _read_parquet(path: Path, root: Path, columns: list[str] | None = None):
    """A parquet file's columns (those it has), or the Problem that it cannot be read.

    A recording killed while writing leaves a file without its footer ("magic bytes not
    found"); any file cut short or overwritten reads the same way, so the finding names the
    file and what pyarrow said, on one line.
    """
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        available = pq.read_schema(path).names
        wanted = None if columns is None else [c for c in columns if c in available]
        return pd.read_parquet(path, columns=wanted), None
    except (pa.ArrowException, OSError) as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return None, Problem(str(path.relative_to(root)), "a complete, readable parquet file",
                             f"{type(exc).__name__}: {detail}")


def _load_columns(root: Path, columns: list[str]):
    """The frames' columns from every data file, and the problems of files that do not read."""
    import pandas as pd

    files = sorted((root / "data").glob("chunk-*/file-*.parquet"))
    if not files:
        return None, [Problem("data", "parquet files with the frames", "no parquet files under data/")]
    frames, problems = [], []
    for f in files:
        frame, problem = _read_parquet(f, root, columns)
        if problem:
            problems.append(problem)
        else:
            frames.append(frame)
    return (pd.concat(frames, ignore_index=True) if frames and not problems else None), problems


def _flat(value) -> np.ndarray:
    """One cell (a scalar, a list, or a nested array of arrays) as a flat float array."""
    if isinstance(value, np.ndarray) and value.dtype == object:
        return np.concatenate([_flat(v) for v in value]) if value.size else np.zeros(0)
    return np.asarray(value, dtype=float).reshape(-1)


def _as_matrix(series) -> np.ndarray:
    """A parquet column (scalars, lists, or nested lists) as a float (N, k) array."""
    return np.stack([_flat(v) for v in series.to_list()])


def check_values(spec: DatasetSpec, declared: dict, root: Path) -> list[Problem]:
    """NaN only where the contract allows it; episode boundaries and outcome flags agree."""
    numeric = [k for k, f in spec.features.items()
               if k in declared and f.dtype not in VISUAL and f.dtype != "string"]
    flags = {f.nan_unless for f in spec.features.values() if f.nan_unless}
    columns = sorted(set(numeric) | (flags & set(declared)) | {"episode_index", "frame_index"})
    data, problems = _load_columns(root, columns)
    if data is None:
        return problems
    for key in numeric:
        if key not in data:
            problems.append(Problem(key, "a column in the parquet data", "declared but absent"))
            continue
        f = spec.features[key]
        if f.dtype in ("bool",) or f.dtype.startswith("int"):
            continue
        values = _as_matrix(data[key])
        nan_rows = np.isnan(values).any(axis=1)
        if not nan_rows.any():
            continue
        if not f.nan_allowed:
            problems.append(Problem(key, "no NaN values",
                                    f"NaN in {int(nan_rows.sum())} of {len(values)} frames"))
        elif f.nan_unless and f.nan_unless in data:
            flag = np.asarray([bool(np.asarray(v).reshape(-1)[0]) for v in data[f.nan_unless]])
            bad = nan_rows & flag
            if bad.any():
                problems.append(Problem(key, f"NaN only where {f.nan_unless} is false ({f.nan_when})",
                                        f"NaN in {int(bad.sum())} frames where it is true"))
        infinite = np.isinf(values).any(axis=1)
        if infinite.any():
            problems.append(Problem(key, "finite values", f"inf in {int(infinite.sum())} frames"))
    if "next.done" in data:
        done = np.asarray([bool(np.asarray(v).reshape(-1)[0]) for v in data["next.done"]])
        episodes = data["episode_index"].to_numpy()
        last = np.r_[episodes[1:] != episodes[:-1], True]
        if not np.array_equal(done, last):
            problems.append(Problem("next.done", "true exactly on each episode's last frame",
                                    f"{int((done != last).sum())} frames disagree"))
    order = ["throw.success", "complementary_info.thrown", "grasp.success"]
    present = [k for k in order if k in data]
    if len(present) == 3:
        hit, thrown, grasped = (np.asarray([bool(np.asarray(v).reshape(-1)[0]) for v in data[k]])
                                for k in order)
        for child, parent, a, b in (("throw.success", "complementary_info.thrown", hit, thrown),
                                    ("complementary_info.thrown", "grasp.success", thrown, grasped)):
            if (a & ~b).any():
                problems.append(Problem(child, f"true only where {parent} is true",
                                        f"true in {int((a & ~b).sum())} frames where it is false"))
    return problems


def check_videos(declared: dict, root: Path, info: dict) -> list[Problem]:
    """Every video the dataset declares decodes and holds a frame for each of its attempts.

    The episodes' metadata says which file and time span each episode's frames are in; a
    frame is there when the file has one within LeRobot's timestamp tolerance of it. A video
    cut short passes a first-frame check and fails LeRobotDataset only at its last frames.
    """
    import av

    keys = [k for k, f in declared.items() if f.get("dtype") == "video"]
    if not keys:
        return []
    episodes, problems = _episode_table(root)
    fps = float(info.get("fps") or 0)
    for key in keys:
        files = sorted((root / "videos" / key).glob("chunk-*/file-*.mp4"))
        if not files:
            problems.append(Problem(key, "mp4 files under videos/", "none"))
            continue
        try:
            with av.open(str(files[0])) as container:
                next(container.decode(video=0))
        except Exception as exc:  # any decoding failure is the finding
            problems.append(Problem(key, "decodable video", f"{files[0].name}: {exc}"))
            continue
        if episodes is not None and fps > 0 and "video_path" in info:
            problems += _check_video_frames(key, episodes, root, info["video_path"], fps)
    return problems


def _episode_table(root: Path):
    """meta/episodes as one table (None, with the problems, when it cannot be read)."""
    import pandas as pd

    files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not files:
        return None, [Problem("meta/episodes", "parquet files with the episodes' metadata", "none")]
    tables, problems = [], []
    for f in files:
        table, problem = _read_parquet(f, root)
        if problem:
            problems.append(problem)
        else:
            tables.append(table)
    return (pd.concat(tables, ignore_index=True) if not problems else None), problems


def _check_video_frames(key: str, episodes, root: Path, video_path: str, fps: float) -> list[Problem]:
    import av

    columns = [f"videos/{key}/{c}" for c in ("chunk_index", "file_index", "from_timestamp")]
    missing = [c for c in ["episode_index", "length", *columns] if c not in episodes.columns]
    if missing:
        return [Problem(key, f"its episodes' files and time spans in meta/episodes "
                             f"({', '.join(missing)})", "not recorded")]
    problems = []
    for (chunk, file), group in episodes.groupby(columns[:2]):
        path = root / video_path.format(video_key=key, chunk_index=int(chunk), file_index=int(file))
        rel = str(path.relative_to(root))
        try:
            with av.open(str(path)) as container:
                stream = container.streams.video[0]
                stamps = np.array(sorted(float(p.pts * stream.time_base)
                                         for p in container.demux(stream) if p.pts is not None))
        except Exception as exc:  # a missing or unreadable file is the finding
            problems.append(Problem(key, f"a readable video {rel}", str(exc).splitlines()[0]))
            continue
        needed = [(int(row["episode_index"]), i, float(row[columns[2]]) + i / fps)
                  for _, row in group.iterrows() for i in range(int(row["length"]))]
        times = np.array([t for _, _, t in needed])
        gap = np.full(len(times), np.inf)
        if len(stamps):
            after = np.searchsorted(stamps, times).clip(0, len(stamps) - 1)
            before = (after - 1).clip(0)
            gap = np.minimum(np.abs(stamps[after] - times), np.abs(stamps[before] - times))
        missing = np.nonzero(gap > VIDEO_TOLERANCE_S)[0]
        if len(missing):
            episode, frame, t = needed[missing[0]]
            end = f"ends at t = {stamps[-1]:.2f} s ({len(stamps)} frames)" if len(stamps) else "has no frames"
            problems.append(Problem(
                key, f"a frame for each of the {len(needed)} attempts {rel} holds "
                     f"(t = {times.min():.2f}-{times.max():.2f} s)",
                f"{len(missing)} missing, from episode {episode}, attempt {frame} (t = {t:.2f} s) on; "
                f"the video {end}"))
    return problems


def validate_dataset(root: str | Path, spec: DatasetSpec | None = None,
                     check_data: bool = True) -> list[Problem]:
    """All problems of the dataset at `root` against the contract (empty list: valid)."""
    spec = spec or load_spec()
    root = Path(root)
    info_path = root / "meta" / "info.json"
    if not info_path.exists():
        return [Problem("meta/info.json", "a LeRobotDataset v3.0 folder", f"no {info_path}")]
    try:
        info = json.loads(info_path.read_text())
    except json.JSONDecodeError as exc:
        return [Problem("meta/info.json", "valid JSON", str(exc))]
    problems = []
    version = info.get("codebase_version")
    if version != "v3.0":
        problems.append(Problem("codebase_version", "v3.0 (LeRobotDataset format)", str(version)))
    declared = info.get("features", {})
    for key, feature_spec in spec.features.items():
        problems += check_feature_declaration(feature_spec, declared.get(key))
    if check_data and info.get("total_frames", 0) > 0:
        problems += check_values(spec, declared, root)
        problems += check_videos(declared, root, info)
    elif info.get("total_frames", 0) == 0:
        problems.append(Problem("data", "at least one recorded attempt", "0 frames"))
    return problems


def summary_line(root: Path) -> str:
    info = json.loads((Path(root) / "meta" / "info.json").read_text())
    sim = [k for k in info.get("features", {}) if k.startswith("sim.")]
    return (f"{info.get('total_episodes', 0)} episodes, {info.get('total_frames', 0)} attempts, "
            f"{len(info.get('features', {}))} features ({len(sim)} simulator-only)")
