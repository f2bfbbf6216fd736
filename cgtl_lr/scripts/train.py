"""cgtl-train: train a policy config from a recorded grasp-throw dataset.

    cgtl-train --config policies/are_net.yaml --dataset.repo_id=local/sim_seen [--dataset.root=DIR]
               [--steps=N] [--output_dir=DIR] [--policy.backbone=resnet50]
               [--policy.pretrained_backbone_weights=/path/to/resnet18.pth]
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import dataclass, field

import draccus
from lerobot.configs.policies import PreTrainedConfig

import cgtl_lr  # noqa: F401
import cgtl_lr.policies.are_net  # noqa: F401  (registers the are_net config type)
from cgtl_lr.learning.are_net import AreNetTrainConfig, DatasetRef, train_are_net
from cgtl_lr.scripts._exit import exit_now


@dataclass
class TrainConfig(AreNetTrainConfig):
    policy: PreTrainedConfig | None = None
    dataset: DatasetRef = field(default_factory=DatasetRef)


def normalise_args(argv: list[str]) -> list[str]:
    """Accept `--config FILE` / `--config=FILE` for draccus's `--config_path`."""
    out, i = [], 0
    while i < len(argv):
        arg = argv[i]
        if arg == "--config" and i + 1 < len(argv):
            out.append(f"--config_path={argv[i + 1]}")
            i += 2
            continue
        out.append("--config_path=" + arg.split("=", 1)[1] if arg.startswith("--config=") else arg)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    argv = normalise_args(list(sys.argv[1:] if argv is None else argv))
    cfg = draccus.parse(config_class=TrainConfig, args=argv)
    if cfg.policy is None:
        print("cgtl-train: policy: expected a config with a policy section (e.g. --config "
              "policies/are_net.yaml) or --policy.type=are_net", file=sys.stderr)
        return 2
    if cfg.policy.type != "are_net":
        print(f"cgtl-train: policy.type: expected are_net, got {cfg.policy.type!r}", file=sys.stderr)
        return 2
    try:
        result = train_are_net(cfg, cfg.policy)
    except (ValueError, FileNotFoundError, KeyError) as exc:
        print(f"cgtl-train: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({k: result[k] for k in ("train_attempts", "test_attempts", "test_k_mse",
                                             "test_k_mse_of_the_mean_label", "seconds")}, indent=1))
    print(f"test MSE of k on the held-out {result['test_attempts']} attempts: {result['test_k_mse']:.2e} "
          f"(N s/m)^2 (predicting the mean label: {result['test_k_mse_of_the_mean_label']:.2e}; "
          f"the paper reports 4.45e-03)")
    print(f"checkpoint: {cfg.output_dir}/checkpoints/last (AreNetPolicy.from_pretrained)")
    return 0


def entry_point() -> None:
    exit_now(main())


if __name__ == "__main__":
    entry_point()
