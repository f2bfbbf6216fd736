"""Train ARE-Net from a recorded grasp-throw dataset, and measure it (paper II-C, III-D, IV-C).

Labels. For each thrown attempt whose landing was detected, k-bar is the air-resistance
coefficient that explains it: PE-AD (Eqs. 5-6) solved for k with the executed release speed,
the release angle, the measured mass, and the horizontal distance and relative height from the
release point r to the detected landing. Attempts whose k-bar is not finite (no landing seen,
landed farther than a drag-free throw could, ...) are left out and counted.

Training. Smooth-L1 (Eq. 8) on the grasped object's pixels, Adam at 1e-3 with exponential
learning-rate decay and gradient-norm clipping, a seeded 90/10 train/test split by attempt.
Checkpoints are lerobot `save_pretrained` directories (loadable with `from_pretrained`,
pushable with `push_to_hub`). Under `accelerate launch` the training is data-parallel
(learning/distributed.py): each process its own batches, gradients averaged, process 0 writes.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.loading import Attempts, load_attempts, recorded_features
from cgtl_lr.learning.distributed import Processes
from cgtl_lr.physics import NoSolution, held_release, landing_distance
from cgtl_lr.rollout.hindsight import PLAUSIBLE_K_MAX, ThrowLabels, throw_labels

logger = logging.getLogger(__name__)

LABEL_COLUMNS = [S.MASS, S.ACTION, S.THROWN, S.LANDING_DETECTED, S.LANDING_POSITION, S.TARGET,
                 S.EXECUTED_SPEED, S.RELEASE_POSITION, S.RELEASE_ANGLE, S.VALID]
TOUCHDOWN_COLUMNS = [S.TOUCHDOWN_DETECTED, S.TOUCHDOWN_POSITION]


@dataclass
class ThrowGeometry:
    """Per attempt: what PE-AD needs, from the robot-side features of the dataset."""

    speed: np.ndarray
    angle: np.ndarray
    distance: np.ndarray  # horizontal, release point -> label point (touch-down) [m]
    height: np.ndarray  # label point z - release z [m]
    mass: np.ndarray


def label_point(attempts: Attempts) -> np.ndarray:
    """Where each throw's free flight ended: the touch-down, or in a dataset recorded before
    touch-downs were (no landing.touchdown_position) the resting place the camera found."""
    key = S.TOUCHDOWN_POSITION if S.TOUCHDOWN_POSITION in attempts.columns else S.LANDING_POSITION
    return attempts.column(key).astype(float).reshape(-1, 3)


def levers(attempts: Attempts) -> tuple[np.ndarray, np.ndarray]:
    """(lever_offset, lever_velocity) (N, 3) of each throw: where the held object's centre
    left (`cgtl_lr.physics.held_release`); NaN (the tool point's flight) in a dataset
    recorded before they were."""
    n = len(attempts)
    return tuple(attempts.column(k).astype(float).reshape(-1, 3) if k in attempts.columns else np.full((n, 3), np.nan)
                 for k in (S.LEVER_OFFSET, S.LEVER_VELOCITY))


def throw_geometry(attempts: Attempts) -> ThrowGeometry:
    """The held object's centre's flight (its release speed, elevation, and the label point's
    distance along the throw and height from where it left), as the labels'."""
    release = attempts.column(S.RELEASE_POSITION).astype(float).reshape(-1, 3)
    landing = label_point(attempts)
    to_target = attempts.column(S.TARGET).astype(float).reshape(-1, 3)[:, :2] - release[:, :2]
    along = to_target / np.linalg.norm(to_target, axis=1, keepdims=True)
    distance, height, angle, factor = held_release(
        np.sum((landing[:, :2] - release[:, :2]) * along, axis=1), landing[:, 2] - release[:, 2],
        attempts.column(S.RELEASE_ANGLE).astype(float).reshape(-1), *levers(attempts))
    return ThrowGeometry(speed=attempts.column(S.EXECUTED_SPEED).astype(float).reshape(-1) * factor, angle=angle,
                         distance=distance, height=height, mass=attempts.column(S.MASS).astype(float).reshape(-1))


def throw_labels_of(attempts: Attempts, max_k: float = PLAUSIBLE_K_MAX) -> ThrowLabels:
    """k-bar, signed errors and hindsight speed of every attempt (cgtl_lr.rollout.hindsight)."""
    offset, velocity = levers(attempts)
    return throw_labels(attempts.column(S.EXECUTED_SPEED).astype(float).reshape(-1),
                        attempts.column(S.RELEASE_POSITION).astype(float).reshape(-1, 3),
                        attempts.column(S.RELEASE_ANGLE).astype(float).reshape(-1),
                        attempts.column(S.MASS).astype(float).reshape(-1), label_point(attempts),
                        attempts.column(S.TARGET).astype(float).reshape(-1, 3), max_k,
                        lever_offset=offset, lever_velocity=velocity)


def k_labels(attempts: Attempts, max_k: float = PLAUSIBLE_K_MAX,
             max_lateral: float = math.inf) -> tuple[np.ndarray, dict]:
    """k-bar of every attempt (NaN where none explains the throw, or where the touch-down lies
    more than `max_lateral` [m] beside the throw line) and the reasons' counts."""
    labels = throw_labels_of(attempts, max_k)
    counts = {NoSolution(int(r)).name: int((labels.reason == r).sum()) for r in np.unique(labels.reason)}
    implausible = int(np.sum((labels.reason == NoSolution.OK) & ~np.isfinite(labels.k_bar)))
    if implausible:
        counts["OK"] -= implausible
        counts[f"ABOVE_{max_k:g}_N_S_PER_M"] = implausible
    k = labels.k_bar
    with np.errstate(invalid="ignore"):
        beside = np.isfinite(k) & ~(np.abs(labels.lateral_error) <= max_lateral)
    if beside.any():
        counts["OK"] -= int(beside.sum())
        counts[f"BESIDE_THE_THROW_LINE_BY_OVER_{max_lateral:g}_M"] = int(beside.sum())
        k = np.where(beside, np.nan, k)
    return k, {k: v for k, v in counts.items() if v}


def labelled_attempts(root: str | Path, with_images: bool = True, max_k: float = PLAUSIBLE_K_MAX,
                      max_lateral: float = math.inf) -> tuple[Attempts, np.ndarray, dict]:
    """Thrown attempts with a detected touch-down and a finite k-bar up to `max_k` (images
    decoded if asked). A k-bar beyond `max_k` N s/m (2.5x the paper's largest), or a
    touch-down more than `max_lateral` m beside the throw line, means the point seen is not
    where the planned free flight ended; such attempts are left out and counted.
    A dataset without touch-downs is labelled from the resting place (biased: objects bounce
    and slide after they land)."""
    touchdowns = _has_feature(root, S.TOUCHDOWN_POSITION)
    seen_key = S.TOUCHDOWN_DETECTED if touchdowns else S.LANDING_DETECTED
    if not touchdowns:
        logger.warning("%s has no %s: k-bar labels from the resting place", root, S.TOUCHDOWN_POSITION)

    def thrown_and_seen(cols):
        return (cols[S.THROWN].astype(bool).reshape(-1) & cols[seen_key].astype(bool).reshape(-1)
                & cols[S.VALID].astype(bool).reshape(-1))

    sim_cols = ["sim.object_id"] if _has_feature(root, "sim.object_id") else []
    lever_cols = [k for k in (S.LEVER_OFFSET, S.LEVER_VELOCITY) if _has_feature(root, k)]  # (optional)
    attempts = load_attempts(root, LABEL_COLUMNS + (TOUCHDOWN_COLUMNS if touchdowns else []) + lever_cols + sim_cols,
                             videos=[S.COLOR, S.DEPTH] if with_images else [],
                             images=[S.GRASP_MASK] if with_images else [], where=thrown_and_seen)
    k, counts = k_labels(attempts, max_k, max_lateral)
    keep = np.isfinite(k)
    info = {"thrown_and_seen": int(len(attempts)), "labelled": int(keep.sum()),
            "excluded": int((~keep).sum()), "reasons": counts,
            "label_point": "touchdown" if touchdowns else "resting place"}
    return attempts.subset(np.nonzero(keep)[0]), k[keep], info


def _has_feature(root, key: str) -> bool:
    return key in recorded_features(root)


def split(n: int, test_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded train/test split of n attempts (at least one test attempt when n > 1)."""
    order = np.random.default_rng(seed).permutation(n)
    n_test = max(1, int(round(test_fraction * n))) if n > 1 else 0
    return np.sort(order[n_test:]), np.sort(order[:n_test])


# ----------------------------------------------------------------------------- config
@dataclass
class DatasetRef:
    repo_id: str = "local/sim_seen"
    root: str | None = None  # default: outputs/datasets/<repo_id>

    def resolved_root(self) -> Path:
        return Path(self.root) if self.root else Path("outputs") / "datasets" / self.repo_id


@dataclass
class AreNetTrainConfig:
    dataset: DatasetRef = field(default_factory=DatasetRef)
    output_dir: str = "outputs/train/are_net"
    steps: int = 1500
    batch_size: int = 16
    test_fraction: float = 0.1
    seed: int = 0
    log_every: int = 25
    save_every: int = 500
    augment: bool = True  # random quarter turns and mirror images of each batch (k is pose-free)
    # m: throws whose touch-down lies farther than this beside the throw line are not labelled
    # (inf: every throw). The cell aims sideways within 1 cm (README, "Which way the throws
    # went"), so such a touch-down is a misdetection or a release that went wrong, and its
    # k-bar, solved in the throw's plane, says nothing about the object's drag.
    max_lateral_error: float = math.inf
    progress: bool = True


# ----------------------------------------------------------------------------- training
def evaluate_k(policy, attempts: Attempts, labels: np.ndarray, rows: np.ndarray,
               batch_size: int = 16) -> np.ndarray:
    """ARE-Net's k of the grasped object for `rows` (mean of the ARC-map over its mask)."""
    from cgtl_lr.policies.are_net.processor_are_net import batch_from_attempts

    device = next(policy.parameters()).device
    out = []
    policy.eval()
    with torch.no_grad():
        for start in range(0, len(rows), batch_size):
            chunk = rows[start:start + batch_size]
            batch = batch_from_attempts(attempts, chunk, labels, device)
            arc = policy.arc_map(batch[S.COLOR], batch[S.DEPTH], batch[S.MASS])
            out.append(policy.object_k(arc, batch[S.GRASP_MASK], batch[S.ACTION][:, :2]).cpu().numpy())
    return np.concatenate(out) if out else np.zeros(0)


def object_level_errors(attempts: Attempts, labels: np.ndarray, train_rows: np.ndarray, test_rows: np.ndarray,
                        predicted: np.ndarray) -> dict | None:
    """How far ARE-Net's k of the test throws lies from their object's k, taken as the median
    training label of that object, against the same for the median of all training labels;
    None without the simulator's object identities (a real robot's data). One throw's k-bar
    scatters about its object's k by more than the objects' ks differ (README, ARE-Net), so
    the test MSE against single labels hardly tells whether ARE-Net tells objects apart."""
    if "sim.object_id" not in attempts.columns or not len(test_rows):
        return None
    ids = attempts.column("sim.object_id").reshape(-1).astype(int)
    medians = {i: float(np.median(labels[train_rows][ids[train_rows] == i])) for i in np.unique(ids[train_rows])}
    known = np.array([ids[r] in medians for r in test_rows])
    target = np.array([medians[ids[r]] for r in test_rows[known]])
    return {"test_throws": int(known.sum()),
            "median_error": float(np.median(np.abs(predicted[known] - target))),
            "median_error_of_the_median_label": float(np.median(np.abs(np.median(labels[train_rows]) - target)))}


def train_are_net(cfg: AreNetTrainConfig, policy_cfg, processes: Processes | None = None) -> dict:
    from tqdm.auto import tqdm

    from cgtl_lr.policies.are_net.modeling_are_net import AreNetPolicy
    from cgtl_lr.policies.are_net.processor_are_net import batch_from_attempts, dihedral

    processes = processes or Processes()
    main = processes.is_main
    torch.manual_seed(cfg.seed)  # the same initial weights in every process
    rng = np.random.default_rng(processes.seed(cfg.seed))  # each process its own batches
    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    root = cfg.dataset.resolved_root()
    start = time.perf_counter()
    attempts, labels, info = labelled_attempts(root, max_k=policy_cfg.k_max, max_lateral=cfg.max_lateral_error)
    logger.info("k-bar labels: %d thrown attempts with a detected landing, %d labelled, %d "
                "excluded (%s)", info["thrown_and_seen"], info["labelled"], info["excluded"], info["reasons"])
    if main:
        print(f"labels: {info['labelled']} attempts with a finite k-bar, {info['excluded']} excluded "
              f"({', '.join(f'{k}: {v}' for k, v in info['reasons'].items())})")
    if info["labelled"] < 2:
        raise ValueError(f"dataset.repo_id: {root} has {info['labelled']} labelled throws; "
                         f"ARE-Net needs at least 2 (record more episodes)")
    train_rows, test_rows = split(len(labels), cfg.test_fraction, cfg.seed)

    device = processes.device(policy_cfg.device)
    policy = AreNetPolicy(policy_cfg).to(device)
    # Start from the typical label, not k_max / 2: the first updates then refine per object
    # instead of first pulling every pixel down by a factor of two.
    policy.start_at(float(np.median(labels[train_rows])))
    optimizer = policy_cfg.get_optimizer_preset().build(policy.get_optim_params())
    scheduler = policy_cfg.get_scheduler_preset().build(optimizer, cfg.steps)
    model = processes.prepare(policy)  # DDP under accelerate launch: the forward that learns
    if processes.count > 1:  # each process its own augmentations from here on
        torch.manual_seed(processes.seed(cfg.seed))
    log_path = out / "train_log.csv"
    if main:
        with open(log_path, "w", newline="") as f:
            csv.writer(f).writerow(["step", "loss", "k_mse", "test_k_mse", "lr"])
    bar = tqdm(range(1, cfg.steps + 1), desc="ARE-Net", disable=not (cfg.progress and main), dynamic_ncols=True)
    running = []
    for step in bar:
        policy.train()
        rows = rng.choice(train_rows, size=min(cfg.batch_size, len(train_rows)), replace=False)
        batch = batch_from_attempts(attempts, rows, labels, device)
        if cfg.augment:
            batch = dihedral(batch, int(rng.integers(4)), bool(rng.integers(2)))
        loss, metrics = model(batch)
        optimizer.zero_grad()
        processes.backward(loss)
        torch.nn.utils.clip_grad_norm_(policy.parameters(), policy_cfg.grad_clip_norm)
        optimizer.step()
        scheduler.step()
        running.append((metrics["loss"], metrics["k_mse"]))
        if main and (step % cfg.log_every == 0 or step == cfg.steps):
            loss_avg, mse_avg = np.mean(running, axis=0)
            running = []
            lr = optimizer.param_groups[0]["lr"]
            # Watched, never used to pick a checkpoint: the last one is what gets reported.
            test_mse = (float(np.mean((evaluate_k(policy, attempts, labels, test_rows) - labels[test_rows]) ** 2))
                        if len(test_rows) else float("nan"))
            bar.set_postfix(loss=f"{loss_avg:.2e}", k_mse=f"{mse_avg:.2e}", test=f"{test_mse:.2e}", lr=f"{lr:.1e}")
            with open(log_path, "a", newline="") as f:
                csv.writer(f).writerow([step, loss_avg, mse_avg, test_mse, lr])
        if main and (step % cfg.save_every == 0 or step == cfg.steps):
            policy.save_pretrained(out / "checkpoints" / "last")
    predicted = evaluate_k(policy, attempts, labels, test_rows)
    test_mse = float(np.mean((predicted - labels[test_rows]) ** 2)) if len(test_rows) else float("nan")
    baseline = float(np.mean((labels[train_rows].mean() - labels[test_rows]) ** 2)) if len(test_rows) else float("nan")
    result = {
        "dataset": str(root), "steps": cfg.steps, "labels": info,
        "train_attempts": int(len(train_rows)), "test_attempts": int(len(test_rows)),
        "test_index": attempts.index[test_rows].astype(int).tolist(),
        "test_k_mse": test_mse, "test_k_mse_of_the_mean_label": baseline,
        "test_k_to_object": object_level_errors(attempts, labels, train_rows, test_rows, predicted),
        "seconds": time.perf_counter() - start,
        "command": " ".join(["cgtl-train", *sys.argv[1:]]) if Path(sys.argv[0]).name == "cgtl-train" else None,
        "encoder_resolution": policy_cfg.encoder_resolution, "backbone": policy_cfg.backbone,
    }
    if main:
        (out / "checkpoints" / "last" / "train_info.json").write_text(json.dumps(result, indent=1))
        (out / "metrics.json").write_text(json.dumps(result, indent=1))
    processes.wait()  # the checkpoint is whole before any process reads it
    return result


# ----------------------------------------------------------------------------- evaluation
def landing_errors(k: np.ndarray, attempts: Attempts) -> np.ndarray:
    """|predicted - detected| horizontal landing distance of each throw, predicted by PE-AD
    with drag coefficient k (k = 0: the ideal projectile) at the executed speed."""
    g = throw_geometry(attempts)
    predicted = landing_distance(g.speed, g.angle, g.height, g.mass, np.asarray(k, float))
    return np.abs(predicted - g.distance)


def evaluate_are_net(checkpoint: str | Path, root: str | Path, use_test_split: bool = True) -> dict:
    """Test MSE of k and the landing error of LTR vs the ideal projectile, per object."""
    from cgtl_lr.policies.are_net.modeling_are_net import AreNetPolicy

    checkpoint, root = Path(checkpoint), Path(root)
    policy = AreNetPolicy.from_pretrained(str(checkpoint))
    attempts, labels, info = labelled_attempts(root)
    rows = np.arange(len(labels))
    split_file = checkpoint / "train_info.json"
    held_out = "all labelled attempts"
    if use_test_split and split_file.exists():
        trained = json.loads(split_file.read_text())
        if Path(trained["dataset"]).resolve() == root.resolve():
            wanted = set(trained["test_index"])
            rows = np.array([i for i, idx in enumerate(attempts.index) if int(idx) in wanted], int)
            held_out = f"the {len(rows)} held-out test attempts of training"
    k = evaluate_k(policy, attempts, labels, rows)
    sub = attempts.subset(rows)
    ltr = landing_errors(k, sub)
    ipe = landing_errors(np.zeros(len(rows)), sub)
    names = _object_names(root, sub)
    per_object = {}
    for name in sorted(set(names)):
        sel = np.array([n == name for n in names])
        per_object[name] = {"throws": int(sel.sum()), "k_label": float(np.mean(labels[rows][sel])),
                            "k_predicted": float(np.mean(k[sel])),
                            "ltr_median_error": float(np.median(ltr[sel])),
                            "ipe_median_error": float(np.median(ipe[sel]))}
    return {"evaluated_on": held_out, "labels": info,
            "k_mse": float(np.mean((k - labels[rows]) ** 2)) if len(rows) else float("nan"),
            "ltr_median_landing_error": float(np.median(ltr)) if len(rows) else float("nan"),
            "ipe_median_landing_error": float(np.median(ipe)) if len(rows) else float("nan"),
            "per_object": per_object}


def _object_names(root: Path, attempts: Attempts) -> list[str]:
    table = Path(root) / S.OBJECTS_FILE
    if "sim.object_id" not in attempts.columns or not table.exists():
        return ["all"] * len(attempts)  # a real robot's dataset: no object identities
    names = {o["id"]: o["name"] for o in json.loads(table.read_text())}
    return [names.get(int(i), f"object {int(i)}") for i in attempts.column("sim.object_id").reshape(-1)]
