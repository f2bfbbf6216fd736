"""Figures people look at instead of reading numbers: the cell, one attempt."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Lay `fig` out, write it to `path` (making its folder) and close it; the path written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def cell_overview(side: np.ndarray, color: np.ndarray, height: np.ndarray, landing: np.ndarray,
                  path: str | Path, *, landing_pixel=None, target_pixel=None, title: str = "") -> Path:
    """Side view, bin heightmaps (colour, metric depth) and the box camera, in one PNG."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.2), gridspec_kw={"width_ratios": [1.5, 1, 1, 1]})
    axes[0].imshow(side)
    axes[0].set_title("cell (side camera)")
    axes[1].imshow(color)
    axes[1].set_title("bin colour heightmap")
    im = axes[2].imshow(height * 1000, cmap="viridis", vmin=0)
    axes[2].set_title("bin depth heightmap")
    fig.colorbar(im, ax=axes[2], fraction=0.046, label="height above bin floor [mm]")
    axes[3].imshow(landing)
    axes[3].set_title("box camera")
    if target_pixel is not None:
        axes[3].plot(*target_pixel, "c+", ms=14, mew=2, label="target")
    if landing_pixel is not None and np.all(np.isfinite(landing_pixel)):
        axes[3].plot(*landing_pixel, "rx", ms=12, mew=2, label="detected landing")
    if target_pixel is not None or landing_pixel is not None:
        axes[3].legend(loc="lower right", fontsize=8)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, dpi=100)
