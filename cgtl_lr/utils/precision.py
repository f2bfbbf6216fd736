"""The number format the networks compute in: float32, or bfloat16 where the hardware has it.

`precision: auto` (the policies' default) computes in bfloat16 under `torch.autocast` where
the device does bfloat16 natively: a CUDA GPU that supports it, or an x86 CPU with AMX-BF16
(Intel Sapphire Rapids and later; the project's 2-vCPU Xeon has it). Elsewhere it is float32.
Weights, optimiser states and losses stay float32 (autocast casts per operation), so a
checkpoint is the same file either way; only the convolutions' arithmetic changes.
Measured on the 2-vCPU Xeon (bench_policy.py): G-Net's 18-rotation Q_g 3.4x faster.
"""

from __future__ import annotations

import contextlib
import functools
from pathlib import Path

import torch

PRECISIONS = ("auto", "fp32", "bf16")


@functools.lru_cache(maxsize=1)
def cpu_has_native_bf16() -> bool:
    """Whether this CPU multiplies bfloat16 matrices in hardware (AMX-BF16; Linux flags)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    flags = next((line.split(":", 1)[1].split() for line in text.splitlines() if line.startswith("flags")), [])
    return "amx_bf16" in flags


def check_precision(precision: str, field: str = "precision") -> None:
    if precision not in PRECISIONS:
        raise ValueError(f"{field}: expected one of {list(PRECISIONS)}, got {precision!r}")


def compute_dtype(precision: str, device: str | torch.device | None) -> torch.dtype:
    """float32 or bfloat16 for `precision` on `device` (auto: bfloat16 where native)."""
    check_precision(precision)
    if precision == "fp32":
        return torch.float32
    if precision == "bf16":
        return torch.bfloat16
    kind = torch.device(device or "cpu").type
    if kind == "cuda":
        return torch.bfloat16 if torch.cuda.is_available() and torch.cuda.is_bf16_supported() else torch.float32
    return torch.bfloat16 if kind == "cpu" and cpu_has_native_bf16() else torch.float32


def autocast(dtype: torch.dtype, device: str | torch.device | None):
    """A context computing in `dtype` on `device` (float32: no autocast at all)."""
    if dtype == torch.float32:
        return contextlib.nullcontext()
    return torch.autocast(torch.device(device or "cpu").type, dtype=dtype)
