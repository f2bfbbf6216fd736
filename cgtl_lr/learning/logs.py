"""What a training run logs: every update's losses (train_log.csv, TensorBoard) and the
online phase's success round by round (online_rounds.csv, online_rounds.png)."""

from __future__ import annotations

import csv
import logging
from pathlib import Path

from cgtl_lr.rollout.attempt import Attempt

logger = logging.getLogger(__name__)


class RoundLog:
    """The online phase in rounds of `round_attempts` attempts: each round's grasp and throw
    success (the learner's own choices), to online_rounds.csv and online_rounds.png."""

    fields = ["round", "attempts", "grasps", "throws", "hits", "grasp_success", "throw_success", "epsilon"]

    def __init__(self, out: Path, round_attempts: int, enabled: bool = True):
        self.path, self.figure = out / "online_rounds.csv", out / "online_rounds.png"
        self.round_attempts = max(1, round_attempts)
        self.enabled = enabled  # False: counts rounds, writes nothing (a data-parallel run's other processes)

    def add(self, progress: dict, attempt: Attempt, epsilon: float) -> None:
        r = progress.setdefault("round", {"attempts": 0, "grasps": 0, "throws": 0, "hits": 0})
        r["attempts"] += 1
        r["grasps"] += attempt.valid and attempt.grasp_success
        r["throws"] += attempt.thrown
        r["hits"] += attempt.throw_success
        if r["attempts"] >= self.round_attempts:
            rounds = progress.setdefault("rounds", [])
            rounds.append({"round": len(rounds), **r, "grasp_success": r["grasps"] / r["attempts"],
                           "throw_success": r["hits"] / r["throws"] if r["throws"] else float("nan"),
                           "epsilon": epsilon})
            progress["round"] = {"attempts": 0, "grasps": 0, "throws": 0, "hits": 0}
            if self.enabled:
                self.write(rounds)

    def write(self, rounds: list[dict]) -> None:
        with open(self.path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.fields)
            writer.writeheader()
            writer.writerows(rounds)
        try:
            plot_rounds(rounds, self.figure)
        except Exception as exc:  # a figure is a convenience; the csv is written
            logger.warning("online_rounds.png not written: %s", exc)


def plot_rounds(rounds: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cgtl_lr.utils.figures import save_figure

    x = [r["round"] + 1 for r in rounds]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(x, [100 * r["grasp_success"] for r in rounds], "o-", label="grasp success")
    ax.plot(x, [100 * r["throw_success"] for r in rounds], "s-", label="throws into the target")
    ax.set_xlabel(f"online round ({rounds[0]['attempts']} attempts each)")
    ax.set_ylabel("%")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_figure(fig, path, dpi=120)


class TrainLogger:
    def __init__(self, out: Path, resume: bool, enabled: bool = True):
        from torch.utils.tensorboard import SummaryWriter

        self.enabled = enabled  # False: logs nothing (a data-parallel run's other processes)
        if not enabled:
            return
        self.csv_path = out / "train_log.csv"
        self.fields = ["phase", "step", "attempts", "grasp_loss", "throw_loss", "grasp_q",
                       "grasp_success", "throw_success", "epsilon", "lr"]
        if not (resume and self.csv_path.exists()):
            with open(self.csv_path, "w", newline="") as f:
                csv.writer(f).writerow(self.fields)
        self.tb = SummaryWriter(str(out / "tensorboard"))

    def log(self, row: dict) -> None:
        if not self.enabled:
            return
        with open(self.csv_path, "a", newline="") as f:
            csv.writer(f).writerow([row.get(k, "") for k in self.fields])
        for k, v in row.items():
            if isinstance(v, (int, float)) and k not in ("step",):
                self.tb.add_scalar(f"{row['phase']}/{k}", v, row["step"])

    def close(self) -> None:
        if self.enabled:
            self.tb.close()
