"""Training checkpoints: the policy (`save_pretrained`) and, beside it, everything an exact
resume needs (target networks, optimizers, schedulers, random states, online replay data).
A data-parallel run's checkpoint is written by process 0 and holds every process's random
state (learning/distributed.py)."""

from __future__ import annotations

import shutil
from pathlib import Path

import torch

from cgtl_lr.learning.distributed import Processes
from cgtl_lr.learning.replay import AgentBuffers


def rng_state(policy, buffers: list[AgentBuffers]) -> dict:
    return {"torch": torch.get_rng_state(), "policy": policy.rng.bit_generator.state,
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
            "buffers": [(b.grasp.get_state(), b.throw.get_state()) for b in buffers]}


def set_rng_state(training_state: dict, policy, buffers: list[AgentBuffers], process: int = 0) -> None:
    """The random state of process `process` of the run that saved `training_state`; a process
    that run did not have keeps its own fresh seeds."""
    by_process = training_state.get("rng_by_process") or [training_state["rng"]]
    if process >= len(by_process):
        return
    state = by_process[process]
    torch.set_rng_state(state["torch"])
    if state.get("cuda") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    policy.rng.bit_generator.state = state["policy"]
    for b, (g, t) in zip(buffers, state["buffers"]):
        b.grasp.set_state(g)
        b.throw.set_state(t)


def save_checkpoint(out: Path, policy, algo, progress: dict, buffers: list[AgentBuffers],
                    online: AgentBuffers | None, processes: Processes | None = None) -> Path:
    """`out/checkpoints/last`, whole or absent (written beside it, then renamed); every
    process calls it, process 0 writes it."""
    processes = processes or Processes()
    ckpt = out / "checkpoints" / "last"
    rng = rng_state(policy, buffers)
    every = processes.gather(rng) if processes.count > 1 else None
    if not processes.is_main:
        return ckpt
    tmp = out / "checkpoints" / ".last.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    policy.save_pretrained(tmp)
    state = {"algorithm": algo.training_state(), "progress": progress, "rng": rng}
    if every is not None:
        state["rng_by_process"] = every
    if online is not None:  # its observations: append-only chunks beside `last` (written once)
        state["online"] = online.state(online_store_dir(out))
    torch.save(state, tmp / "training_state.pt")
    if ckpt.exists():
        shutil.rmtree(ckpt)
    tmp.rename(ckpt)
    return ckpt


def online_store_dir(out: Path) -> Path:
    """Where a run keeps its online replay's observations (`AgentBuffers.state`)."""
    return out / "checkpoints" / "online_replay"


def load_training_state(ckpt: Path) -> dict:
    return torch.load(Path(ckpt) / "training_state.pt", weights_only=False)
