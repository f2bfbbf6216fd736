"""The bench's figures: online training curves (paper Fig. 6), Q_g / ARC-map / throwing
compensation maps of sample scenes (Figs. 7-8) and the far-position grasp study."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cgtl_lr.evaluation.tables import DISPLAY  # noqa: E402
from cgtl_lr.utils.figures import save_figure  # noqa: E402


def online_curve(train_log: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(attempts, running grasp success, running throw success) of a run's online phase."""
    rows = []
    with open(train_log) as f:
        for row in csv.DictReader(f):
            if row["phase"] == "online" and row["attempts"]:
                rows.append((int(row["attempts"]), float(row["grasp_success"] or "nan"),
                             float(row["throw_success"] or "nan")))
    arr = np.array(rows, float).reshape(-1, 3)
    return arr[:, 0], arr[:, 1], arr[:, 2]


def training_curves(methods_dir: Path, methods: list[str], path: Path) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharex=True)
    drawn = 0
    for method in methods:
        log = methods_dir / method / "train_log.csv"
        if not log.is_file():
            continue
        n, gsr, tsr = online_curve(log)
        if not len(n):
            continue
        axes[0].plot(n, 100 * gsr, label=DISPLAY.get(method, method))
        axes[1].plot(n, 100 * tsr, label=DISPLAY.get(method, method))
        drawn += 1
    if not drawn:
        plt.close(fig)
        raise FileNotFoundError(f"no online training logs under {methods_dir}")
    for ax, name in zip(axes, ("grasp success", "throw success (into the target)")):
        ax.set_xlabel("online training attempts")
        ax.set_ylabel(f"running {name} [%]")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, ncol=2)
    fig.suptitle("Online training (paper Fig. 6): success rates since the online phase began")
    return save_figure(fig, path, dpi=120)


def scene_maps(methods_dir: Path, methods: list[str], path: Path, *, seed: int = 0,
               scenes: int = 2, mass: float = 0.05) -> Path:
    """Colour heightmap, Q_g (best over rotations), ARC-map and compensation map of sample
    bins, for the first trained method that has all three (CGTL when it was trained)."""
    from cgtl_lr.policies.factory import load_trained_policy
    from cgtl_lr.sim.env import GraspThrowEnv

    order = ["cgtl"] + [m for m in methods if m != "cgtl"]
    chosen = next((m for m in order if (methods_dir / m / "checkpoints" / "last" / "config.json").is_file()), None)
    if chosen is None:
        raise FileNotFoundError(f"no trained checkpoint under {methods_dir}")
    policy = load_trained_policy(methods_dir / chosen / "checkpoints" / "last")
    env = GraspThrowEnv()
    try:
        rows = []
        for i in range(scenes):
            obs, _ = env.reset(seed=seed + 100 + i)
            rows.append((obs["color"], policy.maps(obs, mass), policy.choose_grasp(obs)))
    finally:
        env.close()
    columns = ["colour heightmap", "Q_g (best rotation)", "ARC-map k [N s/m]", "compensation v_c [m/s]"]
    fig, axes = plt.subplots(scenes, 4, figsize=(13, 3.3 * scenes), squeeze=False)
    for r, (color, maps, grasp) in enumerate(rows):
        panels = [color, maps["q_g"], maps.get("arc_map"), maps.get("compensation")]
        for c, panel in enumerate(panels):
            ax = axes[r, c]
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(columns[c], fontsize=9)
            if panel is None:
                ax.text(0.5, 0.5, f"{DISPLAY.get(chosen, chosen)} has none", ha="center", va="center")
                continue
            im = ax.imshow(panel, cmap=None if c == 0 else ("magma" if c == 1 else "coolwarm" if c == 3 else "viridis"))
            if c:
                fig.colorbar(im, ax=ax, fraction=0.046)
            ax.plot(*grasp.pixel, "c+", ms=12, mew=2)
    fig.suptitle(f"{DISPLAY.get(chosen, chosen)} on sample bins (paper Figs. 7-8); + the chosen grasp; "
                 f"ARC-map and v_c for a {1000 * mass:.0f} g object", fontsize=10)
    return save_figure(fig, path, dpi=110)


def stick_objects() -> set[str]:
    """The seen objects tagged stick-shaped (the far study's, paper Fig. 8)."""
    from cgtl_lr.sim.objects import load_object_set

    return {o.name for o in load_object_set("seen") if "stick" in o.tags}


def far_study(results: dict, path: Path, table_path: Path | None = None, offsets: dict | None = None) -> Path:
    """Where each method grasps stick-shaped objects with the box near (seen split) and far
    (far_position): the grasp's distance from the centre of mass, and how far the held centre
    left ahead of the release point (signed: + throws farther at the same speed, README "What
    an off-centre grasp gives"), with how many of those throws hit. `offsets` {method: {"near"
    | "far" | "near_ahead" | "far_ahead": [m, ...]}} (`bench_paper.stick_offsets`): each
    grasp's, for the far - near shifts' 95 % intervals (`metrics.mean_shift`) in the table."""
    from cgtl_lr.evaluation.metrics import mean_shift

    sticks = stick_objects()
    rows = []
    for method, by_split in results.items():
        if "far_position" not in by_split or "seen" not in by_split:
            continue
        row = {"method": DISPLAY.get(method, method)}
        for label, split in (("near", "seen"), ("far", "far_position")):
            per = by_split[split]["per_object"]
            mine = {k: v for k, v in per.items() if k in sticks}
            grasps = sum(v["grasps"] for v in mine.values())
            weighted = [v["mean_grasp_offset_from_com"] * v["grasps"] for v in mine.values()
                        if v["mean_grasp_offset_from_com"] is not None and not _nan(v["mean_grasp_offset_from_com"])]
            row[f"{label}_stick_grasps"] = grasps
            row[f"{label}_offset_cm"] = 100 * sum(weighted) / grasps if grasps and weighted else math.nan
            row[f"{label}_tsr"] = (by_split[split]["tsr"]["mean"])
        mine = (offsets or {}).get(method) or {}
        row["shift"] = mean_shift(mine["near"], mine["far"]) if "near" in mine else None
        row["ahead"] = mean_shift(mine["near_ahead"], mine["far_ahead"]) if "near_ahead" in mine else None
        row["ahead_sem"] = {side: 100 * _sem(mine.get(f"{side}_ahead", [])) for side in ("near", "far")}
        rows.append(row)
    if not rows:
        raise ValueError("far study: no method was evaluated on both the seen and the far_position split")
    fig, axes = plt.subplots(2, 1, figsize=(max(5.0, 0.9 * len(rows) + 2), 6.4), sharex=True)
    x = np.arange(len(rows))
    names = [r["method"] for r in rows]
    for ax, key, label in ((axes[0], "offset_cm", "grasp distance from the CoM [cm]"),
                           (axes[1], "ahead", "held centre ahead of the release point [cm]")):
        for dx, side, legend in ((-0.2, "near", "box near (seen split)"), (0.2, "far", "box 30 cm farther")):
            if key == "offset_cm":
                values, errors = [r[f"{side}_offset_cm"] for r in rows], None
            else:
                values = [100 * r["ahead"]["before" if side == "near" else "after"] if r["ahead"] else math.nan
                          for r in rows]
                errors = [r["ahead_sem"][side] for r in rows]
            ax.bar(x + dx, np.nan_to_num(values), 0.4, yerr=None if errors is None else np.nan_to_num(errors),
                   label=legend, capsize=2)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(label, fontsize=8)
    axes[1].set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Stick-shaped objects: where each method grasps\n({', '.join(sorted(sticks))})", fontsize=9)
    save_figure(fig, path, dpi=120)
    if table_path is not None:
        lines = ["| method | near: stick grasps | near: offset from CoM | far: stick grasps | "
                 "far: offset from CoM | far: TSR | far − near [95 % interval] | near: centre ahead | "
                 "far: centre ahead | far − near, centre ahead [95 % interval] |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            ahead = r["ahead"]
            lines.append(f"| {r['method']} | {r['near_stick_grasps']} | {_cm(r['near_offset_cm'])} | "
                         f"{r['far_stick_grasps']} | {_cm(r['far_offset_cm'])} | "
                         f"{'–' if r['far_tsr'] is None else f'{100 * r['far_tsr']:.1f}%'} | {_moved(r['shift'])} | "
                         f"{_signed_cm(ahead, 'before')} | {_signed_cm(ahead, 'after')} | {_moved(ahead)} |")
        table_path.write_text("\n".join(lines) + "\n")
    return path


def _moved(shift: dict | None) -> str:
    """A far - near shift (`metrics.mean_shift`, metres) as the far study's table writes it."""
    if shift is None or _nan(shift["diff"]):
        return "–"
    return (f"{100 * shift['diff']:+.1f} cm [{100 * shift['ci95'][0]:+.1f}, {100 * shift['ci95'][1]:+.1f}]"
            + (" (larger than its interval)" if shift["holds"] else " (within its interval)"))


def _signed_cm(shift: dict | None, side: str) -> str:
    value = math.nan if shift is None else 100 * shift[side]
    return "–" if _nan(value) else f"{value:+.1f} cm"


def _sem(values) -> float:
    """The standard error of a mean; NaN with fewer than two values."""
    return float(np.std(values, ddof=1) / math.sqrt(len(values))) if len(values) > 1 else math.nan


def orderings_figure(rows: list[dict], path: Path) -> Path:
    """Each ordering's difference (`bench_draws.pooled_orderings`): every draw's (grey, with its
    interval) and the pooled one (green where its interval lies above zero), one row an ordering."""
    fig, ax = plt.subplots(figsize=(7.5, 0.42 * len(rows) + 1.4))
    for i, r in enumerate(rows):
        y = len(rows) - 1 - i
        for j, d in enumerate(r["draws"]):
            dy = 0.2 * (j - (len(r["draws"]) - 1) / 2)
            ax.errorbar(100 * d["diff"], y + dy, xerr=[[100 * (d["diff"] - d["ci95"][0])], [100 * (d["ci95"][1] - d["diff"])]],
                        fmt="o", ms=3, lw=0.8, color="0.6", label="one draw" if i == j == 0 else None)
        lo, hi = r["ci95"]
        ax.errorbar(100 * r["diff"], y, xerr=[[100 * (r["diff"] - lo)], [100 * (hi - r["diff"])]], fmt="s", ms=6, lw=2.2,
                    color="tab:green" if r["holds"] else "tab:red", label="pooled" if i == 0 else None)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_yticks(range(len(rows)), [f"{r['split']}: {DISPLAY.get(r['a'], r['a'])} > {DISPLAY.get(r['b'], r['b'])}"
                                     for r in reversed(rows)], fontsize=8)
    ax.set_xlabel(f"{rows[0]['metric'].upper() if rows else 'TSR'} difference [points], 95 % interval")
    ax.set_title(f"The paper's orderings over {len(rows[0]['draws']) if rows else 0} draws "
                 "(green: pooled interval above zero)", fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    save_figure(fig, path, dpi=120)
    return path


def _nan(x) -> bool:
    return isinstance(x, float) and math.isnan(x)


def _cm(x) -> str:
    return "–" if x is None or _nan(x) else f"{x:.1f} cm"


def hit_windows(result: dict, path: Path, objects: list[str], per_object: int = 4) -> Path:
    """The speeds that hit (bench_throw's sweep, as a share of the drag-free speed) of a few
    grasps of each of `objects`, with the speed each reference chose."""
    rows = [g for name in objects for g in [g for g in result["per_grasp"] if g["object"] == name][:per_object]]
    markers = {"ideal": ("k|", "ideal"), "true_k": ("g^", "true k"), "ltr": ("bo", "LTR"),
               "ltr_mtc": ("m*", "LTR + MTC-Net")}
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(rows) + 1.2))
    for i, g in enumerate(rows):
        ratio = np.asarray(g["sweep_speeds"]) / g["ideal_speed"]
        step = ratio[1] - ratio[0] if len(ratio) > 1 else 0.05
        for r, hit in zip(ratio, g["sweep_hits"]):
            if hit:
                ax.barh(i, step, left=r - step / 2, height=0.6, color="#9ecae1", edgecolor="none")
        for name, (style, label) in markers.items():
            speed = g["speeds"].get(name)
            if speed is not None and np.isfinite(speed):
                ax.plot(speed / g["ideal_speed"], i, style, ms=7, label=label if i == 0 else None)
    ax.set_yticks(range(len(rows)), [f"{g['object']} (c{g['target']})" for g in rows], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("release speed / drag-free speed (blue: the sweep speeds that hit)")
    ax.legend(loc="lower right", fontsize=8)
    return save_figure(fig, path, dpi=110)

