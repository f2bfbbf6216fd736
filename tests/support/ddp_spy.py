"""`cgtl-train ARGS` in a process that `torchrun` (or `accelerate launch`) started, saving what this process's
networks hold before its first update and after each one, with its own (local) losses:

    torchrun --nproc_per_node=2 tests/support/ddp_spy.py SPY_DIR ARGS...

writes SPY_DIR/process{index}-update{n}.pt: {"weights": G-Net's and MTC-Net's tensors,
"losses": the losses this process computed on its own batches in update n}."""

from __future__ import annotations

import sys
from pathlib import Path

import torch

from cgtl_lr.learning.double_dqn import DoubleDQN
from cgtl_lr.scripts.train import main


def trainable_tensors(algo) -> dict[str, torch.Tensor]:
    nets = {"gnet": algo.policy.gnet, "mtc": algo.policy.mtc}
    return {f"{name}.{k}": v.detach().clone() for name, net in nets.items() if net is not None
            for k, v in net.state_dict().items()}


def spy_on_updates(spy_dir: Path) -> None:
    original = DoubleDQN.update

    def update(self, batches):
        where = spy_dir / f"process{self.processes.index}-update{{}}.pt"
        if self.updates == 0:
            torch.save({"weights": trainable_tensors(self), "losses": {}}, str(where).format(0))
        stats = original(self, batches)
        torch.save({"weights": trainable_tensors(self), "losses": dict(stats.losses)},
                   str(where).format(self.updates))
        return stats

    DoubleDQN.update = update


if __name__ == "__main__":
    spy_dir = Path(sys.argv[1])
    spy_dir.mkdir(parents=True, exist_ok=True)
    spy_on_updates(spy_dir)
    sys.exit(main(sys.argv[2:]))
