"""Several draws of `cgtl-bench-paper` pooled: the paper's tables and orderings over every draw's
attempts, and how much each effect moves from one training draw to the next.

A draw is one `cgtl-bench-paper` output directory: one seed, which draws ARE-Net, every G-Net and
throw agent, and the evaluation scenes. One draw's intervals say how well its trained policies
do; they cannot say whether another training draw would order the methods the same way. Pooled,
the attempts of N draws narrow an ordering's interval by about sqrt(N), and the draws' own
differences show the training's spread: an ordering is reported with both (README, "The paper's
experiments": "Pooling draws").
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cgtl_lr.evaluation.metrics import RATE_COUNTS, wilson_interval
from cgtl_lr.evaluation.tables import DISPLAY, orderings, rate_summary, write_tables


@dataclass
class BenchDrawsConfig:
    # cgtl-bench-paper output directories, one a draw (a seed each), all of one preset
    runs: list[str] = field(default_factory=lambda: ["outputs/bench_paper", "outputs/bench_paper_seed1",
                                                      "outputs/bench_paper_seed2"])
    output_dir: str = "outputs/bench_draws"
    # methods whose every draw's checkpoint is also evaluated on every other draw's scenes
    # (`cross_split`), to tell the training draw's effect from the scenes' ("cross" in summary.json)
    cross: list[str] = field(default_factory=list)
    cross_split: str = "seen"
    eval_workers: int = 2  # cross evaluations side by side, one torch thread each (as the bench's)


@dataclass
class Draw:
    """One finished cgtl-bench-paper run: its summary.json, seed and evaluations' metrics."""

    path: Path
    summary: dict
    seed: int
    results: dict  # {method: {split: metrics.json}}

    @property
    def label(self) -> str:
        return f"seed {self.seed}"


def load_draw(path: str | Path) -> Draw:
    """A run directory as a `Draw`; ValueError naming the file when it is not a finished run."""
    path = Path(path)
    summary_path, config_path = path / "summary.json", path / "bench_config.json"
    for needed in (summary_path, config_path):
        if not needed.is_file():
            raise ValueError(f"--runs: {path} has no {needed.name} (expected a finished cgtl-bench-paper "
                             f"output directory)")
    summary = json.loads(summary_path.read_text())
    seed = json.loads(config_path.read_text()).get("seed")
    results: dict = {}
    for method, by_split in summary.get("methods", {}).items():
        for split in by_split:
            metrics_path = path / "methods" / method / f"eval_{split}" / "metrics.json"
            if not metrics_path.is_file():
                raise ValueError(f"--runs: {metrics_path} is missing (summary.json names {method} on {split})")
            results.setdefault(method, {})[split] = json.loads(metrics_path.read_text())
    return Draw(path, summary, int(seed) if seed is not None else -1, results)


def check_draws(draws: list[Draw]) -> None:
    """Draws pool only when they are one preset's and different seeds'."""
    if len(draws) < 2:
        raise ValueError(f"--runs: expected at least two cgtl-bench-paper directories, got {len(draws)}")
    presets = {d.summary.get("preset") for d in draws}
    if len(presets) > 1:
        raise ValueError(f"--runs: expected one preset, got {sorted(map(str, presets))} "
                         f"({', '.join(f'{d.path}: {d.summary.get('preset')}' for d in draws)})")
    seeds = [d.seed for d in draws]
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise ValueError(f"--runs: expected one directory a seed (the same seed is the same draw), "
                         f"got seed {repeated} more than once")


def pool_metrics(per_draw: list[dict]) -> dict:
    """One method's metrics on one split over several draws, in metrics.json's layout: totals
    summed; each rate's `mean` over all pooled attempts and `std` over the draws' rates;
    per_object rows summed (the grasp offset weighted by grasps); throw_truth's counts summed."""
    totals = {k: sum(m["totals"].get(k, 0) for m in per_draw) for k in ("attempts", "grasps", "throws", "hits", "invalid")}
    pooled: dict = {"totals": totals, "draws": len(per_draw)}
    for name, (num, den) in RATE_COUNTS.items():
        rates = [m["totals"][num] / m["totals"][den] for m in per_draw if m["totals"].get(den)]
        pooled[name] = {"mean": totals[num] / totals[den] if totals[den] else math.nan,
                        "std": float(np.std(rates, ddof=1)) if len(rates) > 1 else math.nan}
        totals[name] = pooled[name]["mean"]
    objects: dict = {}
    for m in per_draw:
        for name, row in m.get("per_object", {}).items():
            acc = objects.setdefault(name, {"grasps": 0, "throws": 0, "hits": 0, "overspeed_throws": 0, "_offset": 0.0,
                                            "_with_offset": 0})
            for k in ("grasps", "throws", "hits", "overspeed_throws"):
                acc[k] += row.get(k, 0)
            offset = row.get("mean_grasp_offset_from_com")
            if offset is not None and not math.isnan(offset):
                acc["_offset"] += offset * row["grasps"]
                acc["_with_offset"] += row["grasps"]
    pooled["per_object"] = {
        name: {"grasps": a["grasps"], "throws": a["throws"], "hits": a["hits"], "overspeed_throws": a["overspeed_throws"],
               "tsr": a["hits"] / a["throws"] if a["throws"] else math.nan,
               "mean_grasp_offset_from_com": a["_offset"] / a["_with_offset"] if a["_with_offset"] else math.nan}
        for name, a in sorted(objects.items())}
    truths = [m["throw_truth"] for m in per_draw if m.get("throw_truth")]
    if len(truths) == len(per_draw):
        n = sum(t["throws"] for t in truths)
        pooled["throw_truth"] = {"throws": n}
        for key in ("touchdown_in_target", "rest_in_target", "bounced_out", "detector_agrees"):
            count = sum(t[key]["count"] for t in truths)
            pooled["throw_truth"][key] = {"rate": count / n if n else math.nan, "count": count,
                                          "ci95": wilson_interval(count, n)}
    return pooled


def pool(draws: list[Draw]) -> dict:
    """{method: {split: pooled metrics}} for every method and split that every draw evaluated."""
    methods = [m for m in draws[0].results if all(m in d.results for d in draws)]
    out = {}
    for method in methods:
        splits = [s for s in draws[0].results[method] if all(s in d.results[method] for d in draws)]
        out[method] = {s: pool_metrics([d.results[method][s] for d in draws]) for s in splits}
    return out


def across_draws(diffs: list[float], confidence: float = 0.95) -> list[float]:
    """Student's t interval of the mean of the draws' differences (n - 1 degrees of freedom):
    where the effect of a training draw centres, from these draws alone; NaN with one draw."""
    from scipy import stats

    d = np.asarray(diffs, float)
    if len(d) < 2:
        return [math.nan, math.nan]
    half = float(stats.t.ppf(0.5 + confidence / 2, len(d) - 1)) * float(d.std(ddof=1)) / math.sqrt(len(d))
    return [float(d.mean()) - half, float(d.mean()) + half]


def pooled_orderings(draws: list[Draw], pooled: dict, splits) -> list[dict]:
    """The paper's orderings (`tables.orderings`) over the pooled attempts, each with every
    draw's own difference and interval (`draws`), whether it had the paper's sign in every draw
    (`every_draw`), and the t interval over the draws' differences (`ci95_across_draws`)."""
    own = [{(r["a"], r["b"], r["split"]): r for r in orderings(d.results, splits)} for d in draws]
    rows = []
    for row in orderings(pooled, splits):
        key = (row["a"], row["b"], row["split"])
        mine = [o.get(key) for o in own]
        if any(m is None for m in mine):
            continue
        diffs = [m["diff"] for m in mine]
        rows.append({**row, "draws": [{"seed": d.seed, "diff": m["diff"], "ci95": m["ci95"], "holds": m["holds"]}
                                      for d, m in zip(draws, mine)],
                     "every_draw": bool(all(x > 0 for x in diffs)), "ci95_across_draws": across_draws(diffs)})
    return rows


def pooled_offsets(draws: list[Draw]) -> dict:
    """Every draw's grasp offsets on stick-shaped objects, near and far, one list a method."""
    from cgtl_lr.evaluation.bench_paper import stick_offsets

    out: dict = {}
    for d in draws:
        for method, by in stick_offsets(d.path, d.results).items():
            for side, values in by.items():
                out.setdefault(method, {}).setdefault(side, []).extend(values)
    return out


def draws_summary(draws: list[Draw], pooled: dict, rows: list[dict]) -> dict:
    """summary.json's schema (`bench_paper.paper_summary`), the rates pooled, plus `draws`."""
    import datetime
    import os
    import platform

    return {"preset": draws[0].summary.get("preset"),
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
            "date": datetime.date.today().isoformat(),
            "minutes": round(sum(d.summary.get("minutes", 0.0) for d in draws), 1),
            "methods": {m: {s: rate_summary(r) for s, r in by.items()} for m, by in pooled.items()},
            "orderings": rows,
            "draws": [{"dir": str(d.path), "seed": d.seed, "date": d.summary.get("date"),
                       "machine": d.summary.get("machine"), "minutes": d.summary.get("minutes")} for d in draws]}


def _cross_job(job: tuple) -> tuple:
    """One cross evaluation in a worker process (torch on its share of the cores)."""
    from cgtl_lr.evaluation.bench_paper import BenchPaperConfig, evaluate_method
    from cgtl_lr.utils.threads import configure_torch_threads

    method, checkpoint, split, config, budget, out, workers, key = job
    configure_torch_threads(workers)
    cfg = BenchPaperConfig(rounds=config["rounds"], attempts=config["attempts"], seed=config["seed"], progress=False)
    return key, evaluate_method(method, checkpoint, split, cfg, budget, out)


def cross_evaluate(draws: list[Draw], method: str, split: str, out: Path, workers: int = 2) -> dict:
    """Every draw's `method` checkpoint on every draw's `split` scenes (the scene seed is the
    other draw's; the diagonal is each draw's own evaluation), each in
    out/trained_seed<i>_scenes_seed<j>/ and resumed from there: {"split", "seeds", "cells"
    [train][scenes] {"hits", "throws", "tsr"}, "all", "chi2"} with Pearson's chi-square test of
    one TSR for all cells, for the training draws (rows pooled) and the scene draws (columns)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from scipy.stats import chi2_contingency
    from tqdm.auto import tqdm

    configs = {d.seed: json.loads((d.path / "bench_config.json").read_text()) for d in draws}
    metrics: dict = {}
    todo = []
    for trained in draws:
        checkpoint = trained.path / "methods" / method / "checkpoints" / "last"
        if method not in trained.results or split not in trained.results[method] or not checkpoint.exists():
            raise ValueError(f"--cross: {trained.path} has no {method} checkpoint evaluated on {split}")
        for scenes in draws:
            key = (trained.seed, scenes.seed)
            if trained is scenes:
                metrics[key] = trained.results[method][split]
                continue
            config = {**configs[trained.seed], "seed": scenes.seed}
            todo.append((method, str(checkpoint), split, config, config["budget"],
                         out / f"trained_seed{trained.seed}_scenes_seed{scenes.seed}", workers, key))
    with tqdm(total=len(todo), desc=f"{method} across draws", dynamic_ncols=True) as bar:
        if workers == 1:
            for job in todo:
                key, m = _cross_job(job)
                metrics[key] = m
                bar.update(1)
        else:
            with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
                for key, m in pool.map(_cross_job, todo):
                    metrics[key] = m
                    bar.update(1)
    seeds = [d.seed for d in draws]
    cell = lambda t, s: (metrics[(t, s)]["totals"]["hits"], metrics[(t, s)]["totals"]["throws"])  # noqa: E731

    def chi2(groups: list[list[tuple]]) -> dict:
        table = [[sum(cell(*c)[0] for c in g), sum(cell(*c)[1] - cell(*c)[0] for c in g)] for g in groups]
        stat, p, dof, _ = chi2_contingency(table)
        return {"chi2": float(stat), "dof": int(dof), "p": float(p)}

    hits = sum(cell(t, s)[0] for t in seeds for s in seeds)
    throws = sum(cell(t, s)[1] for t in seeds for s in seeds)
    return {"split": split, "seeds": seeds,
            "cells": [[{"hits": cell(t, s)[0], "throws": cell(t, s)[1],
                        "tsr": cell(t, s)[0] / cell(t, s)[1] if cell(t, s)[1] else math.nan} for s in seeds] for t in seeds],
            "all": {"hits": hits, "throws": throws, "tsr": hits / throws if throws else math.nan,
                    "ci95": wilson_interval(hits, throws)},
            "chi2": {"cells": chi2([[(t, s)] for t in seeds for s in seeds]),
                     "training": chi2([[(t, s) for s in seeds] for t in seeds]),
                     "scenes": chi2([[(t, s) for t in seeds] for s in seeds])}}


def cross_markdown(method: str, cross: dict) -> str:
    """The cross evaluation's TSR table: training draws in rows, scene draws in columns."""
    seeds, cells = cross["seeds"], cross["cells"]
    pct = lambda h, n: f"{100 * h / n:.1f}" if n else "–"  # noqa: E731
    lines = [f"{DISPLAY.get(method, method)}, {cross['split']} split: TSR [%] of each draw's checkpoint on each draw's scenes",
             "", "| trained with \\ scenes of | " + " | ".join(f"seed {s}" for s in seeds) + " | all |",
             "|---" * (len(seeds) + 2) + "|"]
    for i, t in enumerate(seeds):
        row = cells[i]
        lines.append(f"| seed {t} | " + " | ".join(pct(c["hits"], c["throws"]) for c in row)
                     + f" | {pct(sum(c['hits'] for c in row), sum(c['throws'] for c in row))} |")
    cols = [[cells[i][j] for i in range(len(seeds))] for j in range(len(seeds))]
    a = cross["all"]
    lines.append("| all | " + " | ".join(pct(sum(c["hits"] for c in col), sum(c["throws"] for c in col)) for col in cols)
                 + f" | {pct(a['hits'], a['throws'])} ({a['hits']} / {a['throws']}) |")
    tests = "; ".join(f"{name}: chi2 {t['chi2']:.1f}, {t['dof']} dof, p = {t['p']:.2f}" for name, t in cross["chi2"].items())
    return "\n".join(lines) + f"\n\nPearson's chi-square test of one TSR for all cells, training draws, scene draws: {tests}\n"


def run_draws(cfg: BenchDrawsConfig) -> dict:
    """Pool `cfg.runs` into `cfg.output_dir`: summary.json, tables.md (+ CSVs), orderings.png,
    far_study.md / .png. Returns the summary."""
    from cgtl_lr.evaluation import figures

    from cgtl_lr.evaluation.bench_paper import ALL_METHODS

    unknown = [m for m in cfg.cross if m not in ALL_METHODS]
    if unknown:
        raise ValueError(f"--cross: expected method names from {ALL_METHODS}, got {unknown}")
    if not isinstance(cfg.eval_workers, int) or cfg.eval_workers < 1:
        raise ValueError(f"--eval_workers: expected an integer >= 1, got {cfg.eval_workers!r}")
    draws = [load_draw(p) for p in cfg.runs]
    check_draws(draws)
    pooled = pool(draws)
    splits = sorted({s for by in pooled.values() for s in by if s != "far_position"},
                    key=["seen", "unseen", "new_position"].index)
    rows = pooled_orderings(draws, pooled, splits)
    out = Path(cfg.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    header = (f"{len(draws)} draws of preset `{draws[0].summary.get('preset')}` pooled "
              f"({', '.join(f'{d.label}: {d.path}' for d in draws)}): each rate over every draw's attempts, "
              f"± its std over the draws (not over rounds).")
    write_tables(pooled, out, header=header, spread="draws")
    summary = draws_summary(draws, pooled, rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    if rows:
        figures.orderings_figure(rows, out / "orderings.png")
    if any("far_position" in by and "seen" in by for by in pooled.values()):
        figures.far_study(pooled, out / "far_study.png", out / "far_study.md", pooled_offsets(draws))
    if cfg.cross:
        summary["cross"] = {}
        for method in cfg.cross:
            summary["cross"][method] = cross_evaluate(draws, method, cfg.cross_split, out / "cross" / method,
                                                      cfg.eval_workers)
            (out / f"cross_{method}.md").write_text(cross_markdown(method, summary["cross"][method]))
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary
