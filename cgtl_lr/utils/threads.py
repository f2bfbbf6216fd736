"""How many threads torch may use in this process.

Two torch processes with two threads each on a 2-core machine thrash (an update took ~9 s
against 1-1.8 s with one thread each): every command gives torch the cores divided by the
processes it runs (`processes`), or what `CGTL_TORCH_THREADS` says.
"""

from __future__ import annotations

import os


def torch_threads(processes: int = 1) -> int:
    env = os.environ.get("CGTL_TORCH_THREADS")
    if env:
        return max(1, int(env))
    return max(1, (os.cpu_count() or 1) // max(1, processes))


def configure_torch_threads(processes: int = 1) -> int:
    """Set torch's intra-op threads for one of `processes` processes; returns the number."""
    import torch

    n = torch_threads(processes)
    torch.set_num_threads(n)
    return n
