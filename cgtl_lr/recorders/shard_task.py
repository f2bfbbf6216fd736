"""One shard of a sharded recording: where it lives, its repo id, and the task that records it
in a worker (a local process of recorders/shards.py or a Ray task of recorders/ray_shards.py)."""

from __future__ import annotations

import os
from pathlib import Path

from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.recorders.episodes import record_episodes


def shard_root(root: Path, index: int) -> Path:
    return root.parent / f".{root.name}.shards" / f"shard-{index:02d}"


def shard_repo_id(cfg: RecordConfig, index: int) -> str:
    return f"{cfg.dataset.repo_id}_shard{index}"


def record_shard(cfg: RecordConfig, root: str, repo_id: str, episode_ids: list[int], queue, threads: int) -> dict:
    """One shard, in a fresh process or Ray worker; `queue.put(event)` reports progress."""
    # N workers share the cores: software GL, the video encoders and BLAS each get a share,
    # not a thread per core each (which would make N workers slower than one).
    for var in ("LP_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)
    os.environ["CGTL_TORCH_THREADS"] = str(threads)  # a trained policy's torch, too
    import cgtl_lr  # noqa: F401  (GL backend in the fresh process)
    from cgtl_lr.utils.threads import configure_torch_threads

    configure_torch_threads()

    return record_episodes(cfg, Path(root), repo_id, episode_ids, progress=queue.put, encoder_threads=threads)
