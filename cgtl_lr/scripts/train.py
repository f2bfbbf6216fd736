"""cgtl-train: train a policy config from a recorded grasp-throw dataset.

    cgtl-train --config policies/are_net.yaml [--dataset.repo_id=local/sim_seen] [--steps=N]
    cgtl-train --config policies/cgtl.yaml [--policy.type=g_ipe] [--offline_steps=N]
               [--online.attempts=N] [--policy.are_net_path=outputs/train/are_net/checkpoints/last]
               [--policy.device=cuda] [--resume=true] [--output_dir=DIR]

The policy type (`--policy.type=`, or else `policy.type` in the file) picks the trainer:
`are_net` trains ARE-Net alone; every CGTL-family type (cgtl, cgtl_i, cgtl_minus, g_ltr, g_ipe,
rpgt, cgtl_1 ... cgtl_4) runs ARE-Net (loaded or trained), then Double DQN offline and online.
The run goes to outputs/train/<policy.type> unless `--output_dir` is given.

Data-parallel on several GPUs or machines (learning/distributed.py; README: "Past one machine"):
    accelerate launch --num_processes=N [--multi_gpu] -m cgtl_lr.scripts.train --config ...
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs.policies import PreTrainedConfig

import cgtl_lr  # noqa: F401
import cgtl_lr.policies.are_net  # noqa: F401  (registers the are_net config type)
import cgtl_lr.policies.cgtl  # noqa: F401  (registers the CGTL-family config types)
from cgtl_lr.learning.are_net import AreNetTrainConfig, DatasetRef, train_are_net
from cgtl_lr.learning.cgtl_training import CGTLTrainPipeline as CGTLTrain, train_cgtl
from cgtl_lr.learning.distributed import Processes, local_processes
from cgtl_lr.scripts._exit import exit_now
from cgtl_lr.utils.threads import configure_torch_threads
from cgtl_lr.scripts.flags import FlagError, parse_flags


@dataclass
class AreNetTrain(AreNetTrainConfig):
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


def _flag_value(argv: list[str], flag: str) -> str | None:
    """The value of the last `--flag=VALUE` or `--flag VALUE` (as draccus reads it), or None."""
    value = None
    for i, arg in enumerate(argv):
        if arg.startswith(flag + "="):
            value = arg.split("=", 1)[1]
        elif arg == flag and i + 1 < len(argv):
            value = argv[i + 1]
    return value


def policy_type(argv: list[str]) -> str | None:
    """The policy type the command line names (`--policy.type=`), or else its config file's."""
    import yaml

    kind = _flag_value(argv, "--policy.type")
    if kind is not None:
        return kind
    config = _flag_value(argv, "--config_path")
    if config is None:
        return None
    path = Path(config)
    if not path.is_file():
        raise FileNotFoundError(f"--config: no such file: {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"--config: {path} is not valid YAML ({exc.__class__.__name__})") from None
    policy = data.get("policy") if isinstance(data, dict) else None
    return policy.get("type") if isinstance(policy, dict) else None


def config_class(kind: str) -> type:
    """What `cgtl-train` parses for a policy type: ARE-Net's trainer or the CGTL family's."""
    return AreNetTrain if kind == "are_net" else CGTLTrain


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    argv = normalise_args(list(sys.argv[1:] if argv is None else argv))
    # each of this machine's training processes its share of the cores (CGTL_TORCH_THREADS overrides)
    configure_torch_threads(local_processes())
    try:
        kind = policy_type(argv)
    except (FileNotFoundError, ValueError) as exc:
        print(f"cgtl-train: {exc}", file=sys.stderr)
        return 2
    from cgtl_lr.policies.cgtl import METHOD_CONFIGS

    known = ["are_net", *METHOD_CONFIGS]
    if kind is None and ("--help" in argv or "-h" in argv):  # the flags depend on the type
        print(__doc__.strip() + "\n\nEach type's flags: cgtl-train --policy.type=TYPE --help")
        return 0
    if kind not in known:
        print(f"cgtl-train: policy.type: expected one of {known} (in the --config file or as "
              f"--policy.type=...), got {kind!r}", file=sys.stderr)
        return 2
    try:
        cfg = parse_flags(config_class(kind), argv)
        processes = Processes.launched()  # one, or those of `accelerate launch`
        main_process = processes.is_main
        if kind == "are_net":
            result = train_are_net(cfg, cfg.policy, processes)
            processes.close()
            return report_are_net(cfg, result) if main_process else 0
        result = train_cgtl(cfg, cfg.policy, processes)
        processes.close()
        return report_cgtl(result) if main_process else 0
    except (FlagError, ValueError, FileNotFoundError, KeyError) as exc:
        print(f"cgtl-train: {exc}", file=sys.stderr)
        return 2


def report_are_net(cfg, result: dict) -> int:
    print(json.dumps({k: result[k] for k in ("train_attempts", "test_attempts", "test_k_mse",
                                             "test_k_mse_of_the_mean_label", "seconds")}, indent=1))
    print(f"test MSE of k on the held-out {result['test_attempts']} attempts: {result['test_k_mse']:.2e} "
          f"(N s/m)^2 (predicting the mean label: {result['test_k_mse_of_the_mean_label']:.2e}; "
          f"the paper reports 4.45e-03)")
    print(f"checkpoint: {cfg.output_dir}/checkpoints/last (AreNetPolicy.from_pretrained)")
    return 0


def report_cgtl(result: dict) -> int:
    print(json.dumps(result, indent=1))
    print(f"{result['policy']}: {result['offline_steps']} offline updates, {result['online_attempts']} "
          f"online attempts (grasp success {100 * result['online_grasp_success']:.0f} %, throws into "
          f"the target {100 * result['online_throw_success']:.0f} %) in {result['seconds']:.0f} s")
    print(f"checkpoint: {result['checkpoint']} (load with cgtl_lr.policies.factory.load_trained_policy)")
    return 0


def entry_point() -> None:
    exit_now(main())


if __name__ == "__main__":
    entry_point()
