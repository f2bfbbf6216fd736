"""Learning-rate schedules missing from lerobot's registry, registered into it."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.optim.schedulers import LRSchedulerConfig
from torch.optim import Optimizer
from torch.optim.lr_scheduler import ExponentialLR, LRScheduler


@LRSchedulerConfig.register_subclass("exponential_decay")
@dataclass
class ExponentialDecaySchedulerConfig(LRSchedulerConfig):
    """lr_t = lr_0 * gamma^t, stepped once per optimisation step (the paper's 'decay')."""

    gamma: float = 0.999
    num_warmup_steps: int = 0

    def build(self, optimizer: Optimizer, num_training_steps: int) -> LRScheduler:
        return ExponentialLR(optimizer, gamma=self.gamma)
