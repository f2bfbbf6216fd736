"""The shards of a recording as Ray tasks (`cgtl-record --executor=ray --workers=N`).

Each shard is one task (`record_shard`: one simulator, episodes seeded from (--seed, e) as
in every recording), scheduled by Ray on any node with `ray.cpus_per_task` free CPUs. The
shards are written under the dataset root's folder (`shard_root`), which on a cluster must be
a filesystem every node mounts at the same path; the driver merges them as a local recording
does. A task whose worker or node dies is run again by Ray (`ray.max_retries`); the new run
opens its shard, restores it from the journal (recorders/journal.py) and records only the
episodes not yet finished there, so none is lost or recorded twice. A task that fails for any
other reason (a bug, a full disk) is not retried: its error ends the recording, the finished
episodes of every shard stay on disk, and `--resume=true` carries on.

The driver connects to `ray.address` ("auto", HOST:PORT) or, without one, starts a Ray
instance on this machine (on the loopback address) and stops it at the end; a Ray connection
the caller opened already (`ray.init` before `record`) is used as it is and left open.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.recorders.shard_task import record_shard, shard_repo_id
from cgtl_lr.recorders.writer import RecordingError

# Ray's own switch (ray_constants) that keeps a Ray instance it starts on 127.0.0.1; read when
# ray is imported, so set only for the local instance, before the first import.
LOOPBACK_ONLY = ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")


def connect(cfg: RecordConfig):
    """`ray`, initialised; and whether this call started it (and so must shut it down)."""
    if cfg.ray.address is None:
        os.environ.setdefault(*LOOPBACK_ONLY)
    import ray

    if ray.is_initialized():
        return ray, False
    if cfg.ray.address not in (None, "auto"):
        check_reachable(cfg.ray.address)
    try:
        ray.init(address=cfg.ray.address, include_dashboard=False, log_to_driver=False)
    except ConnectionError as exc:
        raise RecordingError(f"ray.address: no Ray cluster at {cfg.ray.address!r} ({exc}); start one "
                             f"with `ray start --head` or leave --ray.address out") from None
    return ray, True


def check_reachable(address: str, timeout: float = 10.0) -> None:
    """Fail at once when HOST:PORT takes no connection (ray.init would wait minutes)."""
    import socket

    host, _, port = address.rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except ValueError:
        raise RecordingError(f"ray.address: expected auto or HOST:PORT, got {address!r}") from None
    except OSError as exc:
        raise RecordingError(f"ray.address: no Ray cluster answers at {address} ({exc.strerror or exc}); "
                             f"start one with `ray start --head` or leave --ray.address out") from None


def run_on_ray(cfg: RecordConfig, jobs: list[tuple[int, Path, list[int]]],
               progress: Callable[[dict], None]) -> list[dict]:
    """Each (index, shard root, episodes) as a Ray task; their counts, in the jobs' order."""
    ray, started = connect(cfg)
    queue = None
    try:
        from ray.util.queue import Queue

        queue = Queue()  # the tasks' progress events (an actor)
        task = ray.remote(num_cpus=cfg.ray.cpus_per_task, max_retries=cfg.ray.max_retries)(record_shard)
        refs = [task.remote(cfg, str(s), shard_repo_id(cfg, i), ids, queue, cfg.ray.cpus_per_task)
                for i, s, ids in jobs]
        pending = list(refs)
        while pending:
            _, pending = ray.wait(pending, num_returns=len(pending), timeout=0.1)
            for event in queue.get_nowait_batch(queue.qsize()):
                progress(event)
        for event in queue.get_nowait_batch(queue.qsize()):
            progress(event)
        return [result(ray, ref, i) for ref, (i, _, _) in zip(refs, jobs)]
    finally:
        if queue is not None:
            queue.shutdown()
        if started:
            ray.shutdown()


def result(ray, ref, index: int) -> dict:
    """A finished task's counts; a task that failed for good as a `RecordingError` (or its own
    error, which Ray re-raises as an instance of the same class)."""
    try:
        return ray.get(ref)
    except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
            ray.exceptions.OutOfMemoryError, ray.exceptions.TaskUnschedulableError) as exc:
        raise RecordingError(
            f"executor: the Ray task of shard {index} failed after its retries "
            f"({type(exc).__name__}); its finished episodes are on disk, run again with "
            f"--resume=true") from None

