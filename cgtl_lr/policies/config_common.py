"""What every cgtl_lr policy config shares: one decision per observation (no frame windows),
Adam with gradient clipping and exponential learning-rate decay (paper III-D)."""

from __future__ import annotations

from lerobot.optim.optimizers import AdamConfig

from cgtl_lr.policies.schedulers import ExponentialDecaySchedulerConfig


class SingleStepAdamPolicy:
    """Mix in before `PreTrainedConfig`; the config defines optimizer_lr, lr_decay and
    grad_clip_norm (and optionally optimizer_weight_decay)."""

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr, weight_decay=getattr(self, "optimizer_weight_decay", 0.0),
                          grad_clip_norm=self.grad_clip_norm)

    def get_scheduler_preset(self) -> ExponentialDecaySchedulerConfig:
        return ExponentialDecaySchedulerConfig(gamma=self.lr_decay)
