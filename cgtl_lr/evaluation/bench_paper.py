"""The paper's experiments in simulation, in one command (Tables I-IV, Figs. 6-8).

    cgtl-bench-paper [--preset=reduced|full] [--methods='[cgtl,g_ipe]'] [--output_dir=DIR]

1. The offline data (`dataset`, recorded with recorders/<preset's recording>.yaml if missing).
2. One ARE-Net for every method (the same budget and seed; or `are_net_path`).
3. Each method of Table I and the Table IV ablations trained with `cgtl-train`'s code from
   policies/cgtl.yaml and `--policy.type=<method>`, with the preset's budget: the same offline
   updates, online attempts and seed for all.
4. Each trained method, and the heuristic (no training), evaluated with `cgtl-eval`'s code on
   the seen, unseen and new-position splits (and the far position for the far study).
5. tables.md and table_*.csv in the paper's layout beside its numbers; figures: online
   training curves (Fig. 6), Q_g / ARC-map / compensation maps of sample scenes (Figs. 7-8),
   the far-position grasp study (where on stick-shaped objects each method grasps).

Every stage writes its results to its own directory and is skipped when they are there, so a
killed bench resumes where it stopped. Presets: `reduced` finishes on a 2-core CPU within 2
hours; `full` is the paper's budget (1,000 ARE-Net samples, 2,000 training attempts, ResNet-50)
and wants a GPU.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cgtl_lr.evaluation.runner import EvalSettings
from cgtl_lr.evaluation.tables import (ABLATION_METHODS, TABLE_I_III_METHODS, orderings, rate_summary,
                                      tsr_ordering, write_tables)

logger = logging.getLogger(__name__)

ALL_METHODS = TABLE_I_III_METHODS + [m for m in ABLATION_METHODS if m not in TABLE_I_III_METHODS]

# What a preset changes of the training defaults (`training_defaults`).
PRESETS = {
    # 2-core CPU, under 2 hours: the defaults (ResNet-18 at 224 px on the CPU, ARE-Net 300
    # steps on sim_seen, 300 offline updates) with half the online attempts (about 10 min a
    # method with the CQL term and the depth shortcut; README).
    "reduced": {"online_attempts": 100},
    # The paper's budget (III-D): >= 1,000 ARE-Net samples, 2,000 training attempts, ResNet-50.
    "full": {"recording": "sim_seen_full", "are_net_steps": 3000, "offline_steps": 2000,
             "online_attempts": 2000, "backbone": "resnet50", "are_backbone": "resnet50", "device": "cuda"},
}


def training_defaults() -> dict:
    """The budget `cgtl-train --config policies/cgtl.yaml` runs with: the defaults of its
    config dataclasses, and recorders/sim_seen.yaml, which records their offline data."""
    from cgtl_lr.learning.cgtl_training import CGTLTrainConfig
    from cgtl_lr.policies.cgtl import CGTLConfig

    train, policy = CGTLTrainConfig(), CGTLConfig()
    return {"recording": "sim_seen", "are_net_steps": train.are_net.steps,
            "offline_steps": train.offline_steps, "online_attempts": train.online.attempts,
            "backbone": policy.backbone, "are_backbone": policy.are_backbone, "device": policy.device}


@dataclass
class BenchPaperConfig:
    preset: str = "reduced"
    methods: list[str] = field(default_factory=lambda: list(ALL_METHODS))
    splits: list[str] = field(default_factory=lambda: ["seen", "unseen", "new_position"])
    # cgtl-eval's defaults (the paper's 3 rounds of 20 attempts on each split)
    rounds: int = EvalSettings.rounds
    attempts: int = EvalSettings.attempts  # per round
    far_study: bool = True  # also evaluate on the far position and compare grasp offsets
    output_dir: str = "outputs/bench_paper"
    are_net_path: str | None = None  # reuse an ARE-Net checkpoint instead of training one
    dataset_repo_id: str | None = None  # offline data other than the preset's recording
    dataset_root: str | None = None
    # Overrides of the preset's budget (None: the preset's).
    offline_steps: int | None = None
    online_attempts: int | None = None
    are_net_steps: int | None = None
    backbone: str | None = None  # G-Net's (fcn, or a ResNet)
    are_backbone: str | None = None  # ARE-Net's ResNet
    device: str | None = None
    seed: int = 0
    progress: bool = True

    def budget(self) -> dict:
        if self.preset not in PRESETS:
            raise ValueError(f"preset: expected one of {list(PRESETS)}, got {self.preset!r}")
        budget = {**training_defaults(), **PRESETS[self.preset]}
        for key in ("offline_steps", "online_attempts", "are_net_steps", "backbone", "are_backbone", "device"):
            if getattr(self, key) is not None:
                budget[key] = getattr(self, key)
        if budget["device"] == "cuda":
            import torch

            if not torch.cuda.is_available():
                logger.warning("no CUDA device: the %s preset runs on the CPU (slowly)", self.preset)
                budget["device"] = "cpu"
        return budget

    def validate(self) -> None:
        from cgtl_lr.evaluation.splits import SPLITS

        unknown = [m for m in self.methods if m not in ALL_METHODS]
        if unknown:
            raise ValueError(f"methods: expected names from {ALL_METHODS}, got {unknown}")
        bad = [s for s in self.splits if s not in SPLITS or s == "custom"]
        if bad:
            raise ValueError(f"splits: expected names from {[s for s in SPLITS if s != 'custom']}, got {bad}")
        self.budget()


# ----------------------------------------------------------------------------- stages
def ensure_dataset(recording: str, progress: bool) -> tuple[str, Path]:
    """The offline dataset of a recorder config (recorders/<recording>.yaml), recorded if missing."""
    import draccus

    from cgtl_lr.paths import config_root
    from cgtl_lr.recorders.config import RecordConfig
    from cgtl_lr.recorders.recorder import record

    path = config_root() / "recorders" / f"{recording}.yaml"
    cfg = draccus.parse(config_class=RecordConfig, config_path=str(path), args=[])
    root = cfg.dataset.resolved_root()
    if (root / "meta" / "info.json").is_file():
        return cfg.dataset.repo_id, root
    print(f"recording the offline data ({path.name}) into {root}")
    cfg.progress = progress
    record(cfg)
    return cfg.dataset.repo_id, root


def ensure_are_net(cfg: BenchPaperConfig, budget: dict, repo_id: str, root: Path, out: Path) -> str:
    from cgtl_lr.learning.are_net import AreNetTrainConfig, DatasetRef, train_are_net
    from cgtl_lr.policies.are_net import AreNetConfig

    if cfg.are_net_path:
        return cfg.are_net_path
    ckpt = out / "are_net" / "checkpoints" / "last"
    if (out / "are_net" / "metrics.json").is_file() and (ckpt / "config.json").is_file():
        return str(ckpt)
    print(f"training ARE-Net ({budget['are_net_steps']} steps, {budget['are_backbone']})")
    train_are_net(AreNetTrainConfig(dataset=DatasetRef(repo_id, str(root)), output_dir=str(out / "are_net"),
                                    steps=budget["are_net_steps"], seed=cfg.seed, progress=cfg.progress),
                  AreNetConfig(backbone=budget["are_backbone"], device=budget["device"]))
    return str(ckpt)


def train_args(method: str, cfg: BenchPaperConfig, budget: dict, repo_id: str, root: Path,
               are_net: str, run_dir: Path) -> list[str]:
    """`cgtl-train`'s arguments for one method: policies/cgtl.yaml, the method's policy type and
    the preset's budget."""
    from cgtl_lr.paths import policies_root

    return [f"--config_path={policies_root() / 'cgtl.yaml'}", f"--policy.type={method}",
            f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", f"--output_dir={run_dir}",
            f"--offline_steps={budget['offline_steps']}", f"--online.attempts={budget['online_attempts']}",
            f"--policy.backbone={budget['backbone']}", f"--policy.are_backbone={budget['are_backbone']}",
            f"--policy.are_net_path={are_net}", f"--policy.device={budget['device']}",
            f"--seed={cfg.seed}", f"--progress={str(cfg.progress).lower()}",
            "--resume=true"]  # a killed bench continues this method's run where it stopped


def train_method(method: str, cfg: BenchPaperConfig, budget: dict, repo_id: str, root: Path,
                 are_net: str, out: Path) -> Path:
    """Train one method (policies/cgtl.yaml, `--policy.type=<method>`) with the preset's budget."""
    import draccus

    import cgtl_lr.policies.cgtl  # noqa: F401  (registers the method types draccus parses)
    from cgtl_lr.learning.cgtl_training import CGTLTrainPipeline, train_cgtl

    run_dir = out / "methods" / method
    ckpt = run_dir / "checkpoints" / "last"
    if (run_dir / "metrics.json").is_file():
        return ckpt
    args = train_args(method, cfg, budget, repo_id, root, are_net, run_dir)
    train_cfg = draccus.parse(config_class=CGTLTrainPipeline, args=args)
    print(f"training {method}: {budget['offline_steps']} offline updates, "
          f"{budget['online_attempts']} online attempts")
    train_cgtl(train_cfg, train_cfg.policy)
    return ckpt


def evaluate_method(method: str, checkpoint: Path | None, split: str, cfg: BenchPaperConfig,
                    budget: dict, out: Path) -> dict:
    from cgtl_lr.evaluation.runner import EvalConfig, EvalPolicyConfig, evaluate

    eval_dir = out / "methods" / method / f"eval_{split}"
    if (eval_dir / "metrics.json").is_file():
        return json.loads((eval_dir / "metrics.json").read_text())
    policy = EvalPolicyConfig(type=method, path=None if checkpoint is None else str(checkpoint),
                              device=budget["device"])
    evaluate(EvalConfig(policy=policy, eval=EvalSettings(split=split, rounds=cfg.rounds, attempts=cfg.attempts),
                        output_dir=str(eval_dir), seed=cfg.seed, progress=cfg.progress))
    return json.loads((eval_dir / "metrics.json").read_text())  # as written: NaN is null


# ----------------------------------------------------------------------------- the bench
def run_bench(cfg: BenchPaperConfig) -> dict:
    from cgtl_lr.evaluation import figures

    cfg.validate()
    budget = cfg.budget()
    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    (out / "bench_config.json").write_text(json.dumps({**vars(cfg), "budget": budget}, indent=1))
    if cfg.dataset_repo_id:
        repo_id = cfg.dataset_repo_id
        root = Path(cfg.dataset_root) if cfg.dataset_root else Path("outputs") / "datasets" / repo_id
        if not (root / "meta" / "info.json").is_file():
            raise FileNotFoundError(f"dataset_root: no LeRobot dataset at {root}")
    else:
        repo_id, root = ensure_dataset(budget["recording"], cfg.progress)
    are_net = ensure_are_net(cfg, budget, repo_id, root, out)
    splits = list(cfg.splits) + (["far_position"] if cfg.far_study and "far_position" not in cfg.splits else [])
    if cfg.far_study and "seen" not in splits:
        splits.insert(0, "seen")
    results: dict[str, dict] = {"heuristic": {}}
    timings: dict[str, float] = {}
    for split in splits:
        results["heuristic"][split] = evaluate_method("heuristic", None, split, cfg, budget, out)
    for method in cfg.methods:
        t0 = time.perf_counter()
        ckpt = train_method(method, cfg, budget, repo_id, root, are_net, out)
        results[method] = {split: evaluate_method(method, ckpt, split, cfg, budget, out) for split in splits}
        timings[method] = round(time.perf_counter() - t0, 1)
        print(f"{method}: " + ", ".join(
            f"{s} TSR {_fmt(results[method][s]['tsr']['mean'])}" for s in splits) + f" ({timings[method]:.0f} s)")
    seconds = time.perf_counter() - started
    header = (f"Preset `{cfg.preset}`: ARE-Net {budget['are_net_steps']} steps, "
              f"{budget['offline_steps']} offline updates + {budget['online_attempts']} online attempts "
              f"per method, {budget['backbone']}, {cfg.rounds} rounds of {cfg.attempts} attempts per "
              f"split, seed {cfg.seed}; {seconds / 60:.0f} min in all (this run's stages).")
    tables = write_tables(results, out, header=header)
    ordering = {s: tsr_ordering(results, s) for s in cfg.splits if s in ("seen", "unseen", "new_position")}
    figure_paths = []
    for name, make in (("fig6_training_curves.png", lambda p: figures.training_curves(out / "methods", cfg.methods, p)),
                       ("fig7_maps.png", lambda p: figures.scene_maps(out / "methods", cfg.methods, p, seed=cfg.seed)),
                       ("far_study.png", lambda p: figures.far_study(results, p, out / "far_study.md",
                                                                     stick_offsets(out, results)))):
        try:
            make(out / name)
            figure_paths.append(str(out / name))
        except Exception as exc:  # a figure must not lose the tables already written
            logger.warning("%s not written: %s", name, exc)
    summary = paper_summary(results, cfg.preset, seconds, splits)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "run.json").write_text(json.dumps({"budget": budget, "timings": timings, "tables": str(tables),
                                              "figures": figure_paths, "tsr_ordering": ordering}, indent=1))
    return summary


def stick_offsets(out: Path, results: dict) -> dict:
    """{method: {"near" | "far": grasp offsets from the CoM [m]}}: each grasp of a stick-shaped
    object in the method's seen and far_position evaluations (their attempts.csv)."""
    import csv

    from cgtl_lr.evaluation.figures import stick_objects

    sticks, found = stick_objects(), {}
    for method, by_split in results.items():
        if not {"seen", "far_position"} <= set(by_split):
            continue
        found[method] = {}
        for label, split in (("near", "seen"), ("far", "far_position")):
            path = out / "methods" / method / f"eval_{split}" / "attempts.csv"
            rows = list(csv.DictReader(path.open())) if path.is_file() else []
            found[method][label] = [float(r["grasp_offset_from_com"]) for r in rows
                                    if r["object"] in sticks and r["grasp_offset_from_com"] not in ("", "nan")]
    return found


def paper_summary(results: dict, preset: str, seconds: float, splits) -> dict:
    """summary.json's one schema (README, "The paper's experiments"): {"preset", "machine",
    "date", "minutes", "methods": {METHOD: {SPLIT: {"gsr"|"tsr"|"cr": {"mean", "std", "ci95"},
    "throws"}}}, "orderings": [{"a", "b", "split", "metric", "diff", "ci95", "holds"}]}."""
    import datetime
    import os
    import platform

    return {"preset": preset, "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
            "date": datetime.date.today().isoformat(), "minutes": round(seconds / 60, 1),
            "methods": {m: {s: rate_summary(r) for s, r in by.items()} for m, by in results.items()},
            "orderings": orderings(results, [s for s in splits if s != "far_position"])}


def _fmt(x) -> str:
    return "n/a" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{100 * x:.0f}%"
