"""Render one recorded attempt to a PNG: heightmaps, grasp, landing images and outcome."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cgtl_lr.datasets import schema as S  # noqa: E402
from cgtl_lr.datasets.schema import CELL_FILE  # noqa: E402
from cgtl_lr.utils.figures import save_figure  # noqa: E402


def _image(value) -> np.ndarray:
    """A LeRobot image/video tensor (C, H, W) in [0, 1] as (H, W, C) uint8."""
    arr = value.numpy() if hasattr(value, "numpy") else np.asarray(value)
    arr = np.moveaxis(arr, 0, -1) if arr.shape[0] in (1, 3) else arr
    return np.clip(arr * 255.0, 0, 255).astype(np.uint8)


def _scalar(sample, key, default=float("nan")):
    if key not in sample:
        return default
    value = sample[key]
    value = value.numpy() if hasattr(value, "numpy") else np.asarray(value)
    return value.reshape(-1)


def project_to_landing_camera(point, camera: dict) -> np.ndarray | None:
    if camera is None or point is None or not np.all(np.isfinite(point)):
        return None
    rel = np.asarray(point, float) - np.asarray(camera["position"], float)
    focal = (camera["height"] / 2) / np.tan(np.deg2rad(camera["fovy_deg"]) / 2)
    distance = -rel[2]
    return np.array([rel[0] / distance * focal + camera["width"] / 2 - 0.5,
                     -rel[1] / distance * focal + camera["height"] / 2 - 0.5])


def default_output(repo_id: str, index: int) -> Path:
    """Where `cgtl-dataset show` draws attempt `index` without --output: under outputs/."""
    return Path("outputs") / "datasets" / f"{repo_id}_views" / f"attempt_{index}.png"


def render_attempt(root: str | Path, index: int, output: str | Path, repo_id: str = "local/dataset") -> Path:
    """Frame `index` (global attempt index) of the dataset at `root`, drawn to `output`."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(root)
    dataset = LeRobotDataset(repo_id, root=root, video_backend="pyav", depth_output_unit="m")
    if not 0 <= index < len(dataset):
        raise IndexError(f"expected an attempt index in [0, {len(dataset) - 1}] (the dataset holds "
                         f"{len(dataset)} attempts), got {index}")
    sample = dataset[index]
    cell = json.loads((root / CELL_FILE).read_text()) if (root / CELL_FILE).exists() else {}
    camera = cell.get("landing_camera")

    color = _image(sample[S.COLOR])
    height_mm = sample[S.DEPTH].numpy()[0] * 1000.0
    before, after = _image(sample[S.LANDING_BEFORE]), _image(sample[S.LANDING_AFTER])
    diff = np.abs(after.astype(int) - before.astype(int)).max(axis=2)
    action = _scalar(sample, S.ACTION)
    grasped = bool(_scalar(sample, S.GRASP_SUCCESS, [False])[0])
    thrown = bool(_scalar(sample, S.THROWN, [False])[0])
    hit = bool(_scalar(sample, S.THROW_SUCCESS, [False])[0])
    mass = float(_scalar(sample, S.MASS, [np.nan])[0])
    pixel = _scalar(sample, S.LANDING_PIXEL, [np.nan, np.nan])
    target = _scalar(sample, S.TARGET, [np.nan] * 3)
    error = float(_scalar(sample, S.LANDING_ERROR, [np.nan])[0])
    mask = sample[S.GRASP_MASK].numpy()[0] if S.GRASP_MASK in sample else None

    fig, axes = plt.subplots(2, 3, figsize=(13, 8.6))
    ax = axes[0, 0]
    ax.imshow(color)
    u, v, rot = action[0], action[1], action[2]
    angle = np.pi * rot / 18
    d = np.array([np.cos(angle), -np.sin(angle)]) * 34  # 85 mm open fingers at 1.25 mm/px
    ax.plot([u - d[0], u + d[0]], [v - d[1], v + d[1]], "w--", lw=1.5)
    ax.plot(u, v, "r+", ms=12, mew=2)
    ax.set_title(f"colour heightmap, grasp ({u:.0f}, {v:.0f}) at {rot * 10:.0f} deg")
    im = axes[0, 1].imshow(height_mm, cmap="viridis", vmin=0)
    fig.colorbar(im, ax=axes[0, 1], fraction=0.046, label="height [mm]")
    axes[0, 1].set_title("depth heightmap")
    axes[0, 2].imshow(color)
    if mask is not None and mask.any():
        overlay = np.zeros((*mask.shape, 4))
        overlay[mask > 0.5] = (1, 0, 0, 0.55)
        axes[0, 2].imshow(overlay)
    axes[0, 2].set_title("grasped object's mask (heightmap difference)")
    axes[1, 0].imshow(before)
    axes[1, 0].set_title("box camera before the throw")
    axes[1, 1].imshow(after)
    axes[1, 1].set_title("box camera after the throw")
    axes[1, 2].imshow(diff, cmap="magma")
    target_px = project_to_landing_camera(target, camera)
    for ax in (axes[1, 1], axes[1, 2]):
        if target_px is not None:
            ax.plot(*target_px, "c+", ms=16, mew=2, label="target")
        if np.all(np.isfinite(pixel)):
            ax.plot(*pixel, "rx", ms=12, mew=2, label="detected landing")
    axes[1, 2].set_title("image difference")
    if target_px is not None or np.all(np.isfinite(pixel)):
        axes[1, 2].legend(loc="lower right", fontsize=8)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    episode, frame = int(sample["episode_index"]), int(sample["frame_index"])
    if not grasped:
        outcome = "grasp failed"
    elif not thrown:
        outcome = f"grasped ({1000 * mass:.0f} g), not thrown"
    else:
        speed = action[3]
        where = "into the target" if hit else ("missed" if np.isfinite(error) else "landing not seen")
        dist = f", {100 * error:.1f} cm from the target" if np.isfinite(error) else ""
        outcome = f"grasped {1000 * mass:.0f} g, thrown at {speed:.2f} m/s: {where}{dist}"
    fig.suptitle(f"episode {episode}, attempt {frame}: {outcome}")
    return save_figure(fig, output, dpi=90)
