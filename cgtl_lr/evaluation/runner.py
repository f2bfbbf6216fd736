"""Evaluate a grasp-throw policy in the simulated cell: rounds of attempts on one split.

A round is `attempts` attempts (paper: 3 rounds of 20). It starts from a freshly dropped bin;
when the bin is empty the objects are dropped again ("we return them to the robot workspace"),
and so they are after `max_failures_in_a_row` failed grasps in a row (a bin state no grasp
reaches), so every round has the same number of attempts. Round r, refill j uses the seed derived from
(--seed, r, j) and the policy is reset with the round's seed: the same seed gives the same
attempts and the same metrics.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cgtl_lr.evaluation.metrics import TRUTH_UNKNOWN, Outcome, summarize
from cgtl_lr.evaluation.splits import SPLITS, make_split
from cgtl_lr.policies.factory import PolicyChoice
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.utils.jsonable import jsonable

logger = logging.getLogger(__name__)


@dataclass
class EvalSettings:
    split: str = "seen"  # seen | unseen | new_position | far_position | custom
    rounds: int = 3
    attempts: int = 20  # per round
    objects: str | None = None  # custom split: object-set name, directory, or spec files "a.yaml,b.yaml"
    box_offset: list[float] | None = None  # custom split: [dx, dy] of the box [m]
    box_yaw_deg: float | None = None  # custom split: the box's yaw [deg]
    max_invalid: int = 20  # diverged attempts tolerated in a round before giving up
    # The objects are dropped again after this many failed grasps in a row (0: only when the
    # bin is empty; rollout/session.py says why). The failures count.
    max_failures_in_a_row: int = 5

    def validate(self) -> None:
        if self.split not in SPLITS:
            raise ValueError(f"eval.split: expected one of {list(SPLITS)}, got {self.split!r}")
        for name in ("rounds", "attempts"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"eval.{name}: expected an integer >= 1, got {value!r}")
        if not isinstance(self.max_failures_in_a_row, int) or self.max_failures_in_a_row < 0:
            raise ValueError(f"eval.max_failures_in_a_row: expected an integer >= 0 (0: off), "
                             f"got {self.max_failures_in_a_row!r}")


EvalPolicyConfig = PolicyChoice


@dataclass
class EvalConfig:
    policy: EvalPolicyConfig = field(default_factory=EvalPolicyConfig)
    eval: EvalSettings = field(default_factory=EvalSettings)
    scene: SceneConfig = field(default_factory=SceneConfig)
    output_dir: str | None = None  # default: outputs/eval/<policy>_<split>
    seed: int = 0
    progress: bool = True

    def resolved_output_dir(self) -> Path:
        if self.output_dir:
            return Path(self.output_dir)
        name = Path(self.policy.path).name if self.policy.path else self.policy.type
        return Path("outputs") / "eval" / f"{name}_{self.eval.split}"


def round_seed(seed: int, round_index: int, refill: int) -> int:
    return int(np.random.SeedSequence([seed, round_index, refill]).generate_state(1)[0])


def outcome_of(attempt, round_index: int, box=None) -> Outcome:
    """The evaluated outcome of `attempt`; with the cell's `box` (a simulator's), also where the
    thrown object first came down, by the truth (`Outcome.touchdown_compartment`)."""
    offset = math.nan
    if attempt.grasp_success and attempt.truth is not None:
        offset = float(np.linalg.norm(attempt.truth.com_offset[:2]))
    thrown = attempt.throw_outcome is not None
    touchdown = rest = TRUTH_UNKNOWN
    where = {}
    if thrown and attempt.truth is not None and box is not None:
        com = np.asarray(attempt.truth.com_at_first_contact, float)
        touchdown = box.compartment_of(com[:2]) if np.all(np.isfinite(com)) else -1
        rest = int(attempt.truth.rest_compartment)
        at_rest = np.asarray(attempt.truth.rest_position, float)
        if attempt.target_compartment >= 0:
            for name, point in (("touchdown", com), ("rest", at_rest)):
                if np.all(np.isfinite(point)):
                    dx, dy = box.offset_from(int(attempt.target_compartment), point[:2])
                    where.update({f"{name}_dx": float(dx), f"{name}_dy": float(dy)})
            if np.all(np.isfinite(at_rest)):
                where["rest_dz"] = float(at_rest[2] - box.floor_height)
    return Outcome(
        round=round_index, object=attempt.truth.object_name if attempt.grasp_success and attempt.truth else "",
        grasp_success=attempt.grasp_success, thrown=thrown,
        throw_success=thrown and attempt.throw_outcome.success, valid=attempt.valid,
        landing_error=attempt.throw_outcome.landing_error if thrown else math.nan,
        grasp_offset_from_com=offset,
        lever_forward=float(attempt.throw_outcome.lever_offset[0]) if thrown else math.nan,
        speed=attempt.throw_outcome.executed_speed if thrown else math.nan,
        reference_speed=float(attempt.throw.reference_speed) if thrown else math.nan,
        compensation_speed=float(attempt.throw.compensation_speed) if thrown else math.nan,
        overspeed=attempt.throw_outcome.overspeed if thrown else False,
        target_compartment=int(attempt.target_compartment),
        landing_compartment=attempt.throw_outcome.landing_compartment if thrown else -1,
        touchdown_compartment=touchdown, rest_compartment=rest, **where)


def split_of(cfg: EvalConfig):
    s = cfg.eval
    return make_split(s.split, cfg.scene, objects=s.objects, box_offset=s.box_offset,
                      box_yaw_deg=s.box_yaw_deg)


def run_rounds(policy, cfg: EvalConfig, on_attempt=None) -> list[Outcome]:
    """Every attempt of every round, in order: each round is bin sessions from freshly
    dropped bins until it has `eval.attempts` valid attempts. A session ends when the bin is
    empty or after `eval.max_failures_in_a_row` failed grasps in a row."""
    from cgtl_lr.rollout import run_session
    from cgtl_lr.sim.env import GraspThrowEnv

    settings = cfg.eval
    split = split_of(cfg)
    env = GraspThrowEnv(split.scene, objects=split.objects, max_attempts=settings.attempts)
    outcomes: list[Outcome] = []
    try:
        for r in range(settings.rounds):
            policy.reset(round_seed(cfg.seed, r, 0))
            count = {"valid": 0, "invalid": 0}

            def score(attempt, r=r, count=count) -> bool:
                outcome = outcome_of(attempt, r, env.unwrapped.sim.cell.box)
                outcomes.append(outcome)
                count["valid" if attempt.valid else "invalid"] += 1
                if count["invalid"] > settings.max_invalid:
                    raise RuntimeError(f"round {r}: more than eval.max_invalid="
                                       f"{settings.max_invalid} attempts diverged")
                if on_attempt is not None:
                    on_attempt(outcome)
                return count["valid"] >= settings.attempts  # the round is complete

            refill = 0
            while count["valid"] < settings.attempts:
                # bin empty (or the physics diverged): drop the objects again
                run_session(env, policy, round_seed(cfg.seed, r, refill), on_attempt=score,
                            max_failures_in_a_row=settings.max_failures_in_a_row)
                refill += 1
    finally:
        env.close()
    return outcomes


def evaluate(cfg: EvalConfig) -> dict:
    """Run the evaluation, write metrics.json, attempts.csv and a figure; return the metrics."""
    from cgtl_lr.policies.factory import make_policy

    cfg.eval.validate()
    cfg.policy.validate()
    split = split_of(cfg)  # fails on a bad split before a policy is loaded
    out = cfg.resolved_output_dir()
    out.mkdir(parents=True, exist_ok=True)
    policy = make_policy(cfg.policy, seed=cfg.seed, rotations=cfg.scene.grasp.rotations)
    bar = _bar(cfg.eval.rounds * cfg.eval.attempts, cfg.progress, split.name)
    started = time.perf_counter()
    outcomes = run_rounds(policy, cfg, on_attempt=bar)
    bar.close()
    seconds = time.perf_counter() - started
    metrics = summarize(outcomes)
    metrics.update(
        policy=cfg.policy.path or cfg.policy.type,
        policy_type=getattr(getattr(policy, "config", None), "type", None) or getattr(policy, "name", cfg.policy.type),
        seed=cfg.seed, rounds=cfg.eval.rounds, attempts_per_round=cfg.eval.attempts, **split.describe())
    # metrics.json is a function of the seed alone (same seed, same bytes); the wall clock
    # goes beside it.
    (out / "metrics.json").write_text(json.dumps(jsonable(metrics), indent=1))
    (out / "timing.json").write_text(json.dumps({"seconds": round(seconds, 1),
                                                 "attempts": len(outcomes)}, indent=1))
    with open(out / "attempts.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(outcomes[0].as_row()))
        writer.writeheader()
        writer.writerows(o.as_row() for o in outcomes)
    try:
        plot_per_object(metrics, out / "per_object.png")
        if any(math.isfinite(o.touchdown_dx) for o in outcomes):
            plot_landings(outcomes, split.scene.box, out / "landings.png",
                          f"{metrics['policy_type']} on {metrics['split']}")
    except Exception as exc:  # a figure is a convenience; the metrics are already written
        logger.warning("evaluation figure not written: %s", exc)
    return metrics


class _bar:
    """A tqdm bar over attempts showing the running GSR / TSR / CR."""

    def __init__(self, total: int, enabled: bool, split: str):
        from tqdm.auto import tqdm

        self.tqdm = tqdm(total=total, desc=f"eval {split}", unit="attempt", disable=not enabled)
        self.n = self.grasps = self.throws = self.hits = 0

    def __call__(self, o: Outcome) -> None:
        if not o.valid:
            return
        self.n += 1
        self.grasps += o.grasp_success
        self.throws += o.thrown
        self.hits += o.throw_success
        self.tqdm.update(1)
        self.tqdm.set_postfix(gsr=f"{self.grasps / self.n:.0%}",
                              tsr=f"{self.hits / self.throws:.0%}" if self.throws else "-",
                              cr=f"{self.hits / self.n:.0%}")

    def close(self) -> None:
        self.tqdm.close()


def plot_per_object(metrics: dict, path: Path) -> None:
    """Bars of TSR per object, with the number of throws on each bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cgtl_lr.utils.figures import save_figure

    rows = metrics["per_object"]
    names = list(rows)
    tsr = [0.0 if math.isnan(rows[n]["tsr"]) else 100 * rows[n]["tsr"] for n in names]
    fig, ax = plt.subplots(figsize=(max(4.0, 0.6 * len(names) + 1.5), 3.2))
    bars = ax.bar(range(len(names)), tsr, color="#4c72b0")
    for bar, n in zip(bars, names):
        ax.text(bar.get_x() + bar.get_width() / 2, bar.get_height() + 1, str(rows[n]["throws"]),
                ha="center", fontsize=7)
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right", fontsize=7)
    ax.set_ylim(0, 110)
    ax.set_ylabel("TSR [%] (throws on the bars)")
    g, t, c = (metrics[k]["mean"] for k in ("gsr", "tsr", "cr"))
    ax.set_title(f"{metrics['policy_type']} on {metrics['split']}: GSR {100 * g:.0f}%  "
                 f"TSR {100 * t:.0f}%  CR {100 * c:.0f}%", fontsize=9)
    save_figure(fig, path, dpi=120)


def plot_landings(outcomes: list[Outcome], box, path: Path, title: str) -> None:
    """Where each throw's object first came down (the simulator's truth), from the target
    compartment's centre in the box's frame, over the compartment and its walls (grey): rested in the
    target, bounced out (a line to where it rested) or missed by the aim."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from cgtl_lr.utils.figures import save_figure

    half, wall = 100 * box.compartment_size / 2, 100 * box.wall_thickness
    fig, ax = plt.subplots(figsize=(4.6, 4.6))
    ax.add_patch(Rectangle((-half - wall, -half - wall), 2 * (half + wall), 2 * (half + wall), color="0.8"))
    ax.add_patch(Rectangle((-half, -half), 2 * half, 2 * half, color="white"))  # inside its walls
    thrown = [o for o in outcomes if o.valid and o.thrown and math.isfinite(o.touchdown_dx)]
    kinds = {"rested in the target": ("#2a9d47", lambda o: o.rest_compartment == o.target_compartment),
             "bounced out": ("#e08a1e", lambda o: o.touchdown_compartment == o.target_compartment
                             != o.rest_compartment),
             "missed by the aim": ("#c0392b", lambda o: o.touchdown_compartment != o.target_compartment
                                   and o.rest_compartment != o.target_compartment)}
    for label, (colour, test) in kinds.items():
        mine = [o for o in thrown if test(o)]
        for o in mine if label == "bounced out" else []:
            if math.isfinite(o.rest_dx):
                ax.plot([100 * o.touchdown_dx, 100 * o.rest_dx], [100 * o.touchdown_dy, 100 * o.rest_dy],
                        color=colour, lw=0.6, alpha=0.6)
        ax.scatter([100 * o.touchdown_dx for o in mine], [100 * o.touchdown_dy for o in mine], s=12,
                   color=colour, label=f"{label} ({len(mine)})", zorder=3)
    lim = 3 * half + 1.5 * wall
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("touch-down dx, along the box's columns [cm]")
    ax.set_ylabel("touch-down dy, away from the robot [cm]")
    ax.set_title(f"{title}: {len(thrown)} throws (simulator's truth)", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    save_figure(fig, path, dpi=120)
