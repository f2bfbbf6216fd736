"""Data-parallel training under `accelerate launch` (as lerobot-train), one process otherwise.

    accelerate launch --multi_gpu --num_processes=N -m cgtl_lr.scripts.train --config ...
    torchrun --nproc_per_node=N -m cgtl_lr.scripts.train --config ...   (also on CPUs: gloo)

`Processes` is what the trainers see: with one process (no `accelerate launch`, or one
process launched) it does nothing and the run is today's, to the bit. With several it wraps an
`accelerate.Accelerator`:
- the trainable networks are prepared once (DDP: their gradients are averaged over the
  processes in `backward`, so every process makes the same update and holds the same weights);
  the frozen ones (targets, ARE-Net in CGTL training) are left alone;
- each process samples its own batches, seeded from (seed, process index) (process 0: the
  seed itself, as a single-process run); batch sizes are per process;
- process 0 alone logs, shows progress, writes checkpoints, metrics and the online dataset;
  the checkpoint holds every process's random state, so a resume continues each one.
The online phase acts in one simulator, on process 0: each attempt is broadcast, and every
process learns from it with the same updates (cgtl_training.py).
"""

from __future__ import annotations

import os

import numpy as np
import torch


def process_seed(seed: int, index: int) -> int:
    """The seed of process `index` of a run with --seed `seed` (process 0: `seed`)."""
    return seed if index == 0 else int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


WORLD_SIZE_VARS = ("WORLD_SIZE", "PMI_SIZE", "OMPI_COMM_WORLD_SIZE")  # torchrun's, MPI's (as accelerate reads them)


def launched_processes() -> int:
    """Processes `accelerate launch` (torchrun, mpirun) started for this run (1 without)."""
    return max(int(os.environ.get(var, "1")) for var in WORLD_SIZE_VARS)


def local_processes() -> int:
    """Processes of this run on this machine (they share its cores)."""
    return int(os.environ.get("LOCAL_WORLD_SIZE", os.environ.get("WORLD_SIZE", "1")))


class Processes:
    """This process among those of the run: one (`Processes()`), or an `Accelerator`'s."""

    def __init__(self, accelerator=None):
        self.accelerator = accelerator if accelerator is not None and accelerator.num_processes > 1 else None

    @classmethod
    def launched(cls) -> "Processes":
        """The processes `accelerate launch` started, or this one alone."""
        if launched_processes() <= 1:
            return cls()
        try:
            from accelerate import Accelerator, DistributedDataParallelKwargs
        except ImportError:
            raise ValueError("accelerate launch: accelerate is not installed; install the cluster "
                             "extra (pip install -e '.[cluster]')") from None
        # A grasp update leaves the throw network without gradients and a throw update G-Net.
        ddp = DistributedDataParallelKwargs(find_unused_parameters=True)
        # Without a GPU, the processes train on CPUs and talk over gloo (accelerate's MULTI_CPU).
        return cls(Accelerator(kwargs_handlers=[ddp], step_scheduler_with_optimizer=False,
                               cpu=not torch.cuda.is_available()))

    @property
    def count(self) -> int:
        return 1 if self.accelerator is None else self.accelerator.num_processes

    @property
    def index(self) -> int:
        return 0 if self.accelerator is None else self.accelerator.process_index

    @property
    def is_main(self) -> bool:
        return self.index == 0

    def seed(self, seed: int) -> int:
        return process_seed(seed, self.index)

    def device(self, wanted: str | None) -> torch.device:
        """The policy's device: the one asked for, or this process's under `accelerate launch`."""
        return torch.device(wanted or "cpu") if self.accelerator is None else self.accelerator.device

    def prepare(self, module: torch.nn.Module) -> torch.nn.Module:
        """`module` for the forward passes that carry gradients (DDP with several processes)."""
        return module if self.accelerator is None else self.accelerator.prepare_model(module)

    def backward(self, loss: torch.Tensor) -> None:
        if self.accelerator is None:
            loss.backward()
        else:
            self.accelerator.backward(loss)

    def wait(self) -> None:
        if self.accelerator is not None:
            self.accelerator.wait_for_everyone()

    def gather(self, obj) -> list:
        """Every process's `obj`, in process order (on every process)."""
        if self.accelerator is None:
            return [obj]
        from accelerate.utils import gather_object

        return gather_object([obj])

    def share(self, obj=None):
        """Process 0's `obj` on every process."""
        if self.accelerator is None:
            return obj
        from accelerate.utils import broadcast_object_list

        return broadcast_object_list([obj], from_process=0)[0]

    def lead(self, learn):
        """`learn(attempt)` on process 0, which first shares the attempt with the others."""
        if self.accelerator is None:
            return learn

        def shared(attempt) -> None:
            learn(self.share(attempt))

        return shared

    def follow(self, learn) -> None:
        """On the other processes: `learn` each attempt process 0 shares, until its `end_session`."""
        while (attempt := self.share()) is not None:
            learn(attempt)

    def close(self) -> None:
        """The run is over: each process waits for the others, then the process group goes
        (`Accelerator.end_training`). Left to the interpreter's exit, gloo's threads can abort a
        process that has finished its work ("terminate called without an active exception")."""
        if self.accelerator is not None:
            self.accelerator.wait_for_everyone()
            self.accelerator.end_training()

    def end_session(self) -> None:
        """Process 0: the session is over (the followers return from `follow`)."""
        if self.accelerator is not None:
            self.share(None)


class AgentLosses(torch.nn.Module):
    """The trainable networks of Double DQN as one module whose forward is an agent's loss,
    so that DDP sees every pass that carries gradients (G-Net's patch logits included)."""

    def __init__(self, algo):
        super().__init__()
        self.gnet, self.mtc = algo.policy.gnet, algo.policy.mtc
        self.algo = algo  # not a module: its own networks stay outside

    def forward(self, agent: str, batch: dict):
        return getattr(self.algo, f"{agent}_loss")(batch)
