"""Separable image filters on torch tensors, fast on a CPU: a moving maximum and a Gaussian blur.

They give what `F.max_pool2d(x, size, stride=1, padding=size // 2)` and torchvision's
`gaussian_blur` give (the maximum exactly, the blur to float rounding), as a few shifted
elementwise operations a direction instead of a window a pixel (the maximum in log2(size) + 1
of them): on the 18 maps of a bin
(18 x 112 x 112 or 18 x 224 x 224) 20-40x faster on a 2-core CPU (`benchmarks/bench_policy.py`
times the decision they are part of), and the same on any device.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor


def max_filter2d(x: Tensor, size: int | tuple[int, int]) -> Tensor:
    """Maximum over a (rows, columns) window centred on each pixel of x (..., H, W); odd sizes,
    the window clipped at the borders (max_pool2d's implicit -inf padding)."""
    rows, cols = (size, size) if isinstance(size, int) else size
    if rows % 2 == 0 or cols % 2 == 0:
        raise ValueError(f"max_filter2d: expected odd window sizes, got {(rows, cols)}")
    for dim, k in ((-2, rows), (-1, cols)):
        if k == 1:
            continue
        r = k // 2
        pad = (r, r, 0, 0) if dim == -1 else (0, 0, r, r)
        padded = F.pad(x, pad, value=float("-inf"))
        n = x.shape[dim]
        # windows of 2, 4, 8, ... values by doubling, then the last one from two overlapping
        # windows (a maximum may count a value twice): log2(k) + 1 passes instead of k - 1
        width, windows = 1, padded
        while 2 * width <= k:
            m = windows.shape[dim] - width
            windows = torch.maximum(windows.narrow(dim, 0, m), windows.narrow(dim, width, m))
            width *= 2
        x = windows.narrow(dim, 0, n) if width == k else torch.maximum(
            windows.narrow(dim, 0, n), windows.narrow(dim, k - width, n))
    return x


def gaussian_kernel1d(sigma: float, device=None, dtype=torch.float32) -> Tensor:
    """torchvision's Gaussian weights for `sigma`: 2 ceil(2 sigma) + 1 taps, summing to 1."""
    half = int(math.ceil(2 * sigma))
    x = torch.arange(-half, half + 1, device=device, dtype=dtype)
    w = torch.exp(-0.5 * (x / sigma) ** 2)
    return w / w.sum()


# Bytes of maps a block of the blur holds. The 18 maps of a bin at 224 px (3.6 MB): on the 2-vCPU
# Xeon 3 at a time took 2.2 ms against 3.3 at once; on the 2-vCPU AMD EPYC (2026-12-24, alternated
# in one process) all at once 1.4 ms against 2.9 three at a time. The project's machines are EPYCs now.
BLOCK_BYTES = 4_000_000


def gaussian_blur2d(x: Tensor, sigma: float) -> Tensor:
    """x (N, H, W) blurred by a Gaussian of `sigma` pixels, reflecting at the borders (as
    torchvision's `gaussian_blur` with kernel size 2 ceil(2 sigma) + 1), `BLOCK_BYTES` of maps at a time."""
    w = gaussian_kernel1d(sigma, dtype=torch.float64).tolist()
    r = len(w) // 2
    h, wd = x.shape[-2:]
    block = max(1, BLOCK_BYTES // (h * wd * x.element_size()))
    out = torch.empty_like(x)
    for start in range(0, len(x), block):
        padded = F.pad(x[start:start + block, None], (r, r, r, r), mode="reflect")[:, 0]
        rows = padded[:, :h, :] * w[0]
        for i in range(1, len(w)):
            rows.add_(padded[:, i:i + h, :], alpha=w[i])
        part = out[start:start + block]
        torch.mul(rows[:, :, :wd], w[0], out=part)
        for i in range(1, len(w)):
            part.add_(rows[:, :, i:i + wd], alpha=w[i])
    return out
