"""The paper's experiments in simulation, in one command (Tables I-IV, Figs. 6-8).

    cgtl-bench-paper [--preset=reduced|full] [--methods='[cgtl,g_ipe]'] [--output_dir=DIR]

1. The offline data (`dataset`, recorded with recorders/<preset's recording>.yaml if missing).
2. What the methods share by design, computed once: one ARE-Net for every method (or
   `are_net_path`), and one G-Net pretrained offline per grasp reward (`grasp_groups`: the six
   methods whose r_g holds the throw term share one, the four whose r_g is r_0 alone another).
3. Each method of Table I and the Table IV ablations trained with `cgtl-train`'s code from
   policies/cgtl.yaml and `--policy.type=<method>`, starting from its group's G-Net: the same
   offline throw updates, online attempts and seed for all.
4. Each trained method, and the heuristic (no training), evaluated with `cgtl-eval`'s code on
   the seen, unseen and new-position splits (and the far position for the far study), on the
   same seeded scenes (the seed gives every method the same bins and targets), in
   `eval_workers` processes side by side.
5. tables.md and table_*.csv in the paper's layout beside its numbers; figures: online
   training curves (Fig. 6), Q_g / ARC-map / compensation maps of sample scenes (Figs. 7-8),
   the far-position grasp study (where on stick-shaped objects each method grasps).

Every stage writes its results to its own directory and is skipped when they are there, so a
killed bench resumes where it stopped (a run trained with other settings is refused, or with
`retrain_changed` moved aside and redone, with the methods of a G-Net trained again). Presets:
`reduced` is sized for a 2-core CPU within 2 hours; `full` is the paper's budget (1,000 ARE-Net
samples, 2,000 training attempts, ResNet-50) and wants a GPU.
"""

from __future__ import annotations

import datetime
import json
import logging
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from cgtl_lr.evaluation.runner import EvalSettings
from cgtl_lr.evaluation.tables import (ABLATION_METHODS, TABLE_I_III_METHODS, orderings, rate_summary,
                                      tsr_ordering, write_tables)

logger = logging.getLogger(__name__)

ALL_METHODS = TABLE_I_III_METHODS + [m for m in ABLATION_METHODS if m not in TABLE_I_III_METHODS]

# What a preset changes of the training defaults (`training_defaults`). `grasp_offline_steps`:
# the shared G-Nets' offline updates; `offline_steps`: each method's offline throw updates
# (from its group's G-Net); `online_attempts`: each method's online attempts (both agents).
PRESETS = {
    # 2-core CPU, under 2 hours (README, "The paper's experiments"): the fcn G-Net, ARE-Net's
    # 900 steps on sim_seen, the CGTL recipe's 1,600 offline grasp updates once per grasp
    # reward, then 200 throw updates and 100 online attempts a method.
    "reduced": {"grasp_offline_steps": 1600, "offline_steps": 200, "online_attempts": 100},
    # The paper's budget (III-D): >= 1,000 ARE-Net samples, 2,000 training attempts, ResNet-50.
    "full": {"recording": "sim_seen_full", "are_net_steps": 3000, "grasp_offline_steps": 2000,
             "offline_steps": 2000, "online_attempts": 2000, "backbone": "resnet50", "are_backbone": "resnet50",
             "device": "cuda"},
}


def training_defaults() -> dict:
    """The budget `cgtl-train --config policies/cgtl.yaml` runs with: the defaults of its
    config dataclasses, and recorders/sim_seen.yaml, which records their offline data."""
    from cgtl_lr.learning.cgtl_training import CGTLTrainConfig
    from cgtl_lr.policies.cgtl import CGTLConfig

    train, policy = CGTLTrainConfig(), CGTLConfig()
    return {"recording": "sim_seen", "are_net_steps": train.are_net.steps,
            "grasp_offline_steps": train.offline_steps, "offline_steps": train.offline_steps, "online_attempts": train.online.attempts,
            "backbone": policy.backbone, "are_backbone": policy.are_backbone, "device": policy.device}


@dataclass
class BenchPaperConfig:
    preset: str = "reduced"
    methods: list[str] = field(default_factory=lambda: list(ALL_METHODS))
    splits: list[str] = field(default_factory=lambda: ["seen", "unseen", "new_position"])
    # 3 rounds of 50 attempts a split (cgtl-eval's default is the paper's 3 x 20): about 150
    # attempts, so that a 10-point rate difference is resolved
    rounds: int = EvalSettings.rounds
    attempts: int = 50  # per round
    eval_workers: int = 2  # evaluations side by side, each in its own process (1 torch thread each)
    far_study: bool = True  # also evaluate on the far position and compare grasp offsets
    output_dir: str = "outputs/bench_paper"
    are_net_path: str | None = None  # reuse an ARE-Net checkpoint instead of training one
    dataset_repo_id: str | None = None  # offline data other than the preset's recording
    dataset_root: str | None = None
    # Overrides of the preset's budget (None: the preset's).
    grasp_offline_steps: int | None = None
    offline_steps: int | None = None
    online_attempts: int | None = None
    are_net_steps: int | None = None
    backbone: str | None = None  # G-Net's (fcn, or a ResNet)
    are_backbone: str | None = None  # ARE-Net's ResNet
    device: str | None = None
    seed: int = 0
    progress: bool = True
    retrain_changed: bool = False  # a run on disk trained otherwise: refused, or (true) moved aside and redone

    def budget(self) -> dict:
        if self.preset not in PRESETS:
            raise ValueError(f"preset: expected one of {list(PRESETS)}, got {self.preset!r}")
        budget = {**training_defaults(), **PRESETS[self.preset]}
        for key in ("grasp_offline_steps", "offline_steps", "online_attempts", "are_net_steps", "backbone", "are_backbone", "device"):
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
        for name in ("rounds", "attempts", "eval_workers"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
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


def grasp_groups(methods) -> dict[str, list[str]]:
    """{group: methods} of the methods whose G-Net learns the same offline (the same grasp
    reward r_g and the same G-Net), named after the first: pretrained once for all of them."""
    from cgtl_lr.learning.shared_start import GNET_CONFIG_FIELDS
    from cgtl_lr.policies.cgtl import METHOD_CONFIGS
    from cgtl_lr.utils.jsonable import jsonable

    groups: dict[str, list[str]] = {}
    for method in methods:
        c = jsonable(METHOD_CONFIGS[method]())
        key = json.dumps([c["reward"]] + [c[k] for k in GNET_CONFIG_FIELDS], sort_keys=True)
        groups.setdefault(key, []).append(method)
    return {f"grasp_{ms[0]}": ms for ms in groups.values()}


def train_args(method: str, cfg: BenchPaperConfig, budget: dict, repo_id: str, root: Path,
               are_net: str, run_dir: Path, grasp_from: Path | None = None) -> list[str]:
    """`cgtl-train`'s arguments for one method: policies/cgtl.yaml, the method's policy type and
    the preset's budget; with `grasp_from`, its G-Net starts from that shared checkpoint."""
    from cgtl_lr.paths import policies_root

    args = [f"--config_path={policies_root() / 'cgtl.yaml'}", f"--policy.type={method}",
            f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", f"--output_dir={run_dir}",
            f"--offline_steps={budget['offline_steps']}", f"--online.attempts={budget['online_attempts']}",
            f"--policy.backbone={budget['backbone']}", f"--policy.are_backbone={budget['are_backbone']}",
            f"--policy.are_net_path={are_net}", f"--policy.device={budget['device']}",
            f"--seed={cfg.seed}", f"--progress={str(cfg.progress).lower()}",
            "--resume=true",  # a killed bench continues this method's run where it stopped
            # ARE-Net's features of the offline states, computed once for every method
            f"--are_features_cache={run_dir.parent.parent / 'shared' / 'are_features.npz'}"]
    return args + ([f"--grasp_from={grasp_from}"] if grasp_from is not None else [])


# Settings of a saved run that say where things are, or how it reports, not what it learns.
WHERE_AND_HOW_REPORTED = ("output_dir", "root", "dataset_root", "grasp_from", "are_features_cache",
                          "are_net_path", "pretrained_path", "progress", "resume")


def train_once(run_dir: Path, message: str, args: list[str], retrain_changed: bool = False,
               start_again: str = "") -> tuple[Path, bool]:
    """`cgtl-train` with `args` into `run_dir` unless a finished run is there: (its checkpoint,
    whether one there was replaced). A run there whose train_config.json differs from `args` in
    what it learns, or that `start_again` says why to redo, is refused or (`retrain_changed`) moved aside."""
    import draccus

    import cgtl_lr.policies.cgtl  # noqa: F401  (registers the method types draccus parses)
    from cgtl_lr.learning.cgtl_training import CGTLTrainPipeline, train_cgtl
    from cgtl_lr.utils.jsonable import differences, jsonable

    train_cfg = draccus.parse(config_class=CGTLTrainPipeline, args=args)
    saved, replaced = run_dir / "train_config.json", False
    if saved.is_file():
        changed = [name for name in differences(json.loads(saved.read_text()), jsonable(train_cfg))
                   if name.rsplit(".", 1)[-1] not in WHERE_AND_HOW_REPORTED] + [start_again] * bool(start_again)
        if changed and not retrain_changed:
            raise ValueError(f"{run_dir}: trained with other settings than this bench's ({', '.join(changed)}); "
                             f"expected --retrain_changed=true to move it aside and train it again")
        if changed:
            aside = run_dir.with_name(f"{run_dir.name}.before-{datetime.datetime.now():%Y%m%dT%H%M%S}")
            run_dir.rename(aside)
            replaced = True
            print(f"{run_dir.name}: trained with other settings ({', '.join(changed)}), moved to {aside}")
    if not (run_dir / "metrics.json").is_file():
        print(message)
        train_cgtl(train_cfg, train_cfg.policy)
    return run_dir / "checkpoints" / "last", replaced


def ensure_shared_gnet(group: str, methods: list[str], cfg: BenchPaperConfig, budget: dict, repo_id: str,
                       root: Path, are_net: str, out: Path) -> tuple[Path, bool]:
    """The G-Net of a grasp group, trained offline once: the group's first method without
    MTC-Net (`policy.compensation=false`), `grasp_offline_steps` grasp updates, no online phase.
    (Its checkpoint, whether an earlier one was replaced.)"""
    run_dir = out / "shared" / group
    args = train_args(methods[0], cfg, budget, repo_id, root, are_net, run_dir)
    args = [a for a in args if not a.startswith(("--offline_steps=", "--online.attempts="))] + [
        f"--offline_steps={budget['grasp_offline_steps']}", "--online.attempts=0", "--policy.compensation=false"]
    return train_once(run_dir, f"pretraining the G-Net of {', '.join(methods)} ({group}): "
                               f"{budget['grasp_offline_steps']} offline grasp updates, once", args,
                      cfg.retrain_changed)


def train_method(method: str, cfg: BenchPaperConfig, budget: dict, repo_id: str, root: Path,
                 are_net: str, out: Path, grasp_from: Path | None = None, start_again: str = "") -> Path:
    """Train one method (policies/cgtl.yaml, `--policy.type=<method>`) with the preset's budget,
    its G-Net from `grasp_from` (its group's, pretrained offline) where given; `start_again`:
    why a run on disk is to be redone though its settings are the same."""
    run_dir = out / "methods" / method
    return train_once(run_dir, f"training {method}: {budget['offline_steps']} offline "
                               f"{'throw ' if grasp_from is not None else ''}updates, "
                               f"{budget['online_attempts']} online attempts",
                      train_args(method, cfg, budget, repo_id, root, are_net, run_dir, grasp_from),
                      cfg.retrain_changed, start_again)[0]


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


def _evaluate_in_worker(job: tuple) -> tuple[str, str, dict, float]:
    """One evaluation in a worker process of `evaluate_all` (torch on its share of the cores)."""
    from cgtl_lr.utils.threads import configure_torch_threads

    method, checkpoint, split, cfg, budget, out = job
    configure_torch_threads(cfg.eval_workers)
    t0 = time.perf_counter()
    metrics = evaluate_method(method, checkpoint, split, cfg, budget, out)
    return method, split, metrics, time.perf_counter() - t0


def evaluate_all(jobs: list[tuple[str, Path | None]], splits: list[str], cfg: BenchPaperConfig,
                 budget: dict, out: Path) -> tuple[dict, dict]:
    """Every (method, checkpoint) on every split, `cfg.eval_workers` evaluations at a time:
    ({method: {split: metrics}}, {method: seconds of evaluation})."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm.auto import tqdm

    todo = [(m, c, s, replace(cfg, progress=False), budget, out) for m, c in jobs for s in splits]
    results: dict[str, dict] = {m: {} for m, _ in jobs}
    seconds: dict[str, float] = {m: 0.0 for m, _ in jobs}
    bar = tqdm(total=len(todo), desc="evaluations", disable=not cfg.progress, dynamic_ncols=True)

    def done(method, split, metrics, dt) -> None:
        results[method][split] = metrics
        seconds[method] += dt
        bar.update(1)
        bar.set_postfix_str(f"{method} {split} GSR {_fmt(metrics['gsr']['mean'])} TSR {_fmt(metrics['tsr']['mean'])}")

    if cfg.eval_workers == 1:
        for job in todo:
            done(*_evaluate_in_worker(job))
    else:
        with ProcessPoolExecutor(cfg.eval_workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            for future in as_completed([pool.submit(_evaluate_in_worker, job) for job in todo]):
                done(*future.result())
    bar.close()
    return {m: {s: by[s] for s in splits} for m, by in results.items()}, seconds


# ----------------------------------------------------------------------------- the bench
def run_bench(cfg: BenchPaperConfig) -> dict:
    from cgtl_lr.evaluation import figures

    cfg.validate()
    budget = cfg.budget()
    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    before = earlier_sessions(out)  # a resumed bench: the sessions that made what is on disk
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
    timings: dict[str, float] = {"data_and_are_net": round(time.perf_counter() - started, 1)}
    groups = grasp_groups(cfg.methods)
    shared: dict[str, Path] = {}
    redo: dict[str, str] = {}  # the methods whose group's G-Net was trained again
    for group, methods in groups.items():
        t0 = time.perf_counter()
        ckpt, replaced = ensure_shared_gnet(group, methods, cfg, budget, repo_id, root, are_net, out)
        shared.update({m: ckpt for m in methods})
        redo.update({m: f"shared/{group} trained again" for m in methods if replaced})
        timings[group] = round(time.perf_counter() - t0, 1)
    checkpoints: list[tuple[str, Path | None]] = [("heuristic", None)]
    for method in cfg.methods:
        t0 = time.perf_counter()
        checkpoints.append((method, train_method(method, cfg, budget, repo_id, root, are_net, out, shared[method],
                                                 redo.get(method, ""))))
        timings[f"train_{method}"] = round(time.perf_counter() - t0, 1)
    t0 = time.perf_counter()
    results, eval_seconds = evaluate_all(checkpoints, splits, cfg, budget, out)
    timings["evaluations"] = round(time.perf_counter() - t0, 1)
    timings.update({f"eval_{m}": round(t, 1) for m, t in eval_seconds.items()})
    for method in cfg.methods:
        print(f"{method}: " + ", ".join(f"{s} TSR {_fmt(results[method][s]['tsr']['mean'])}" for s in splits))
    seconds = time.perf_counter() - started
    sessions = before["sessions"] + [{"date": datetime.date.today().isoformat(), "minutes": round(seconds / 60, 1)}]
    timings = {k: round(before["timings"].get(k, 0.0) + v, 1) for k, v in timings.items()}
    seconds = 60 * sum(x["minutes"] for x in sessions)
    header = (f"Preset `{cfg.preset}`: ARE-Net {budget['are_net_steps']} steps; one G-Net a grasp reward "
              f"({budget['grasp_offline_steps']} offline updates, shared by "
              + "; ".join(", ".join(ms) for ms in groups.values())
              + f"); then {budget['offline_steps']} offline throw updates + {budget['online_attempts']} online "
              f"attempts per method, {budget['backbone']}, {cfg.rounds} rounds of {cfg.attempts} attempts per "
              f"split on the same seeded scenes, seed {cfg.seed}; {seconds / 60:.0f} min in all "
              f"({len(sessions)} session{'s' * (len(sessions) > 1)}).")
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
    (out / "run.json").write_text(json.dumps({"budget": budget, "shared_gnets": groups, "timings": timings,
                                              "sessions": sessions,
                                              "tables": str(tables),
                                              "figures": figure_paths, "tsr_ordering": ordering}, indent=1))
    return summary


def earlier_sessions(out: Path) -> dict:
    """What a resumed bench adds its own time to: {"sessions": [{"date", "minutes"}], "timings":
    {stage: seconds}} of the sessions before this one (run.json's; a run.json from before it kept
    its sessions counts as one session of summary.json's minutes; none on a fresh run)."""
    run, summary = out / "run.json", out / "summary.json"
    if not run.is_file():
        return {"sessions": [], "timings": {}}
    earlier = json.loads(run.read_text())
    sessions = earlier.get("sessions")
    if sessions is None:
        done = json.loads(summary.read_text()) if summary.is_file() else {}
        sessions = [{"date": done.get("date"), "minutes": float(done.get("minutes", 0.0))}]
    return {"sessions": sessions, "timings": earlier.get("timings", {})}


def stick_offsets(out: Path, results: dict) -> dict:
    """{method: {"near" | "far": grasp offsets from the CoM [m], "near_ahead" | "far_ahead":
    how far the held centre left ahead of the release point [m] (attempts.csv's signed
    `lever_forward`, from the wrist's torque: + throws farther)}}: each grasp (each throw,
    for the signed one) of a stick-shaped object in the method's seen and far_position
    evaluations."""
    import csv

    from cgtl_lr.evaluation.figures import stick_objects

    def finite(rows, key):
        return [float(r[key]) for r in rows if r["object"] in sticks and r.get(key, "") not in ("", "nan")]

    sticks, found = stick_objects(), {}
    for method, by_split in results.items():
        if not {"seen", "far_position"} <= set(by_split):
            continue
        found[method] = {}
        for label, split in (("near", "seen"), ("far", "far_position")):
            path = out / "methods" / method / f"eval_{split}" / "attempts.csv"
            rows = list(csv.DictReader(path.open())) if path.is_file() else []
            found[method][label] = finite(rows, "grasp_offset_from_com")
            found[method][f"{label}_ahead"] = finite(rows, "lever_forward")
    return found


def paper_summary(results: dict, preset: str, seconds: float, splits) -> dict:
    """summary.json's one schema (README, "The paper's experiments"): {"preset", "machine",
    "date", "minutes", "methods": {METHOD: {SPLIT: {"gsr"|"tsr"|"cr": {"mean", "std", "ci95"},
    "throws"}}}, "orderings": [{"a", "b", "split", "metric", "diff", "ci95", "holds"}]}."""
    import os
    import platform

    return {"preset": preset, "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
            "date": datetime.date.today().isoformat(), "minutes": round(seconds / 60, 1),
            "methods": {m: {s: rate_summary(r) for s, r in by.items()} for m, by in results.items()},
            "orderings": orderings(results, [s for s in splits if s != "far_position"])}


def _fmt(x) -> str:
    return "n/a" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{100 * x:.0f}%"
