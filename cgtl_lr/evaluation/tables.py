"""The paper's Tables I-IV, and ours in the same layout (markdown and CSV) beside them.

`results[method][split]` is an evaluation's metrics (metrics.json of `cgtl-eval`): rates as
{"mean", "std"} fractions. Paper numbers are in percent, as printed in the paper.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from cgtl_lr.evaluation.metrics import RATE_COUNTS, difference_interval, wilson_interval

TABLE_I_III_METHODS = ["rpgt", "g_ipe", "g_ltr", "cgtl_minus", "cgtl_i", "cgtl"]
ABLATION_METHODS = ["cgtl_1", "cgtl_2", "cgtl_3", "cgtl_4", "cgtl"]
DISPLAY = {"rpgt": "RPGT", "g_ipe": "G-IPE", "g_ltr": "G-LTR", "cgtl_minus": "CGTL⁻",
           "cgtl_i": "CGTL-I", "cgtl": "CGTL", "cgtl_1": "CGTL(1)", "cgtl_2": "CGTL(2)",
           "cgtl_3": "CGTL(3)", "cgtl_4": "CGTL(4)", "heuristic": "heuristic (no training)"}
# Table IV: which of v_r, m and Q_t (the grasp affordance into MTC-Net) each ablation has.
ABLATION_FACTORS = {"cgtl_1": (False, False, False), "cgtl_2": (True, False, False),
                    "cgtl_3": (True, True, False), "cgtl_4": (True, False, True),
                    "cgtl": (True, True, True)}

# (GSR mean, std, TSR mean, std, CR mean, std) in percent, paper Tables I-III.
PAPER = {
    "seen": {"rpgt": (85.0, 5.0, 80.4, 4.6, 68.3, 7.6), "g_ipe": (78.3, 5.8, 74.5, 8.8, 58.3, 2.9),
             "g_ltr": (81.7, 2.9, 75.5, 6.3, 61.7, 5.8), "cgtl_minus": (83.3, 5.8, 82.0, 4.9, 68.3, 2.9),
             "cgtl_i": (81.7, 2.9, 85.7, 3.8, 70.0, 5.0), "cgtl": (85.0, 8.7, 84.3, 4.7, 71.7, 5.8)},
    "unseen": {"rpgt": (80.0, 8.7, 72.9, 4.7, 58.3, 7.6), "g_ipe": (76.7, 2.9, 60.9, 2.2, 46.7, 2.9),
               "g_ltr": (81.7, 5.8, 63.3, 6.5, 51.7, 7.6), "cgtl_minus": (76.7, 2.9, 73.9, 5.7, 56.7, 2.9),
               "cgtl_i": (80.0, 5.0, 81.3, 1.2, 65.0, 5.0), "cgtl": (83.3, 5.8, 80.0, 7.7, 66.7, 2.9)},
    "new_position": {"rpgt": (75.0, 5.0, 64.4, 5.5, 48.3, 2.9), "g_ipe": (68.3, 2.9, 63.4, 7.3, 43.3, 5.8),
                     "g_ltr": (71.7, 5.8, 65.1, 7.3, 46.7, 7.6),
                     "cgtl_minus": (75.0, 5.0, 68.9, 9.7, 51.7, 5.0),
                     "cgtl_i": (78.3, 2.9, 76.6, 9.1, 60.0, 5.0), "cgtl": (81.7, 5.8, 77.6, 8.1, 63.3, 2.9)},
}
# Table IV (seen objects, means only) in percent: GSR, TSR, CR.
PAPER_ABLATION = {"cgtl_1": (76.7, 67.4, 51.7), "cgtl_2": (78.3, 76.6, 60.0),
                  "cgtl_3": (80.0, 83.3, 66.7), "cgtl_4": (80.0, 77.1, 61.7), "cgtl": (85.0, 84.3, 71.7)}
# The paper's TSR orderings: Tables I-III (seen, unseen, new position) and Table IV (seen).
PAPER_TSR_ORDER = ("cgtl", "cgtl_minus", "g_ltr", "g_ipe")
ABLATION_TSR_ORDER = tuple(sorted(PAPER_ABLATION, key=lambda m: -PAPER_ABLATION[m][1]))
TITLES = {"seen": "Table I: grasping and throwing various (seen) objects",
          "unseen": "Table II: grasping and throwing unseen objects",
          "new_position": "Table III: throwing into a new position (box 10 cm farther)"}


def _pct(x) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}%"


def _rate(metrics: dict, name: str) -> tuple:
    m = metrics.get(name) or {}
    return m.get("mean"), m.get("std")


def table_rows(results: dict, split: str, methods: list[str]) -> list[dict]:
    """One row a method: ours (mean, std) and the paper's, in percent (None where missing)."""
    rows = []
    for method in methods:
        ours = results.get(method, {}).get(split)
        paper = PAPER.get(split, {}).get(method)
        row = {"method": DISPLAY.get(method, method)}
        for i, rate in enumerate(("gsr", "tsr", "cr")):
            mean, std = _rate(ours, rate) if ours else (None, None)
            row[f"{rate}_mean"] = None if mean is None else round(100 * mean, 1)
            row[f"{rate}_std"] = None if std is None else round(100 * std, 1)
            row[f"paper_{rate}_mean"] = paper[2 * i] if paper else None
            row[f"paper_{rate}_std"] = paper[2 * i + 1] if paper else None
        rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    head = ("| method | GSR | TSR | CR | paper GSR | paper TSR | paper CR |\n"
            "|---|---|---|---|---|---|---|\n")

    def cell(row, rate, prefix=""):
        mean, std = row[f"{prefix}{rate}_mean"], row[f"{prefix}{rate}_std"]
        return "–" if mean is None else f"{mean:.1f} ± {std:.1f}%"

    body = "".join(
        f"| {r['method']} | {cell(r, 'gsr')} | {cell(r, 'tsr')} | {cell(r, 'cr')} | "
        f"{cell(r, 'gsr', 'paper_')} | {cell(r, 'tsr', 'paper_')} | {cell(r, 'cr', 'paper_')} |\n"
        for r in rows)
    return head + body


def ablation_rows(results: dict) -> list[dict]:
    rows = []
    for method in ABLATION_METHODS:
        ours = results.get(method, {}).get("seen")
        v_r, m, q = ABLATION_FACTORS[method]
        paper = PAPER_ABLATION[method]
        row = {"method": DISPLAY[method], "v_r": v_r, "m": m, "Q_g_into_MTC": q}
        for i, rate in enumerate(("gsr", "tsr", "cr")):
            mean, std = _rate(ours, rate) if ours else (None, None)
            row[f"{rate}_mean"] = None if mean is None else round(100 * mean, 1)
            row[f"{rate}_std"] = None if std is None else round(100 * std, 1)
            row[f"paper_{rate}_mean"] = paper[i]
        rows.append(row)
    return rows


def markdown_ablation(rows: list[dict]) -> str:
    tick = lambda b: "✓" if b else ""  # noqa: E731
    head = ("| method | v_r | m | Q_g → MTC | GSR | TSR | CR | paper GSR | paper TSR | paper CR |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")

    def cell(row, rate):
        mean, std = row[f"{rate}_mean"], row[f"{rate}_std"]
        return "–" if mean is None else f"{mean:.1f} ± {std:.1f}%"

    return head + "".join(
        f"| {r['method']} | {tick(r['v_r'])} | {tick(r['m'])} | {tick(r['Q_g_into_MTC'])} | "
        f"{cell(r, 'gsr')} | {cell(r, 'tsr')} | {cell(r, 'cr')} | {r['paper_gsr_mean']:.1f}% | "
        f"{r['paper_tsr_mean']:.1f}% | {r['paper_cr_mean']:.1f}% |\n" for r in rows)


def write_tables(results: dict, out: Path, *, header: str = "", extra_methods=("heuristic",),
                 spread: str = "rounds") -> Path:
    """tables.md (all tables) and one CSV a table; returns the markdown file's path. `spread`
    names what the ± is over (rounds; draws where several runs are pooled)."""
    out.mkdir(parents=True, exist_ok=True)
    parts = [header.rstrip() + "\n"] if header else []
    for split, title in TITLES.items():
        methods = TABLE_I_III_METHODS + [m for m in extra_methods if m in results]
        rows = table_rows(results, split, methods)
        _write_csv(out / f"table_{split}.csv", rows)
        parts.append(f"### {title}\n\nmean ± std over {spread}; the paper's numbers beside ours.\n\n"
                     + markdown_table(rows))
    rows = ablation_rows(results)
    _write_csv(out / "table_ablation.csv", rows)
    parts.append("### Table IV: ablations (seen objects)\n\n" + markdown_ablation(rows))
    path = out / "tables.md"
    path.write_text("\n".join(parts))
    return path


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in rows)


def tsr_ordering(results: dict, split: str = "seen",
                 order=("cgtl", "cgtl_minus", "g_ltr", "g_ipe")) -> dict:
    """Whether TSR follows the paper's ordering by more than the round-to-round spread."""
    pairs = []
    for better, worse in zip(order, order[1:]):
        a, b = results.get(better, {}).get(split), results.get(worse, {}).get(split)
        if not a or not b or a["tsr"]["mean"] is None or b["tsr"]["mean"] is None:
            pairs.append({"pair": f"{better} > {worse}", "holds": None})
            continue
        gap = a["tsr"]["mean"] - b["tsr"]["mean"]
        spread = max(a["tsr"]["std"] or 0.0, b["tsr"]["std"] or 0.0)
        pairs.append({"pair": f"{better} > {worse}", "gap": gap, "spread": spread,
                      "holds": bool(gap > spread)})
    return {"split": split, "pairs": pairs,
            "holds": all(p["holds"] for p in pairs) if all(p["holds"] is not None for p in pairs) else None}


def rate_summary(metrics: dict) -> dict:
    """One evaluation as bench-paper's summary.json keeps it: {"gsr"|"tsr"|"cr": {"mean", "std",
    "ci95"}, "throws"}; ci95 is the Wilson 95 % interval of the rate over all its attempts."""
    totals = metrics["totals"]
    out = {}
    for name, (num, den) in RATE_COUNTS.items():
        rate = metrics[name]
        out[name] = {"mean": rate["mean"], "std": rate["std"], "ci95": wilson_interval(totals[num], totals[den])}
    out["throws"] = totals["throws"]
    return out


def orderings(results: dict, splits, metric: str = "tsr") -> list[dict]:
    """The paper's orderings as measured: for each neighbouring pair of PAPER_TSR_ORDER (every
    split) and ABLATION_TSR_ORDER (seen), a's rate minus b's over all attempts, with Newcombe's
    95 % interval; it `holds` where the interval lies above zero. The methods met the same
    seeded scenes, and the interval treats them as independent samples (the wider one)."""
    num, den = RATE_COUNTS[metric]
    pairs = [(split, order) for split in splits for order in [PAPER_TSR_ORDER]]
    pairs += [("seen", ABLATION_TSR_ORDER)] if "seen" in splits else []
    rows = []
    for split, order in pairs:
        for a, b in zip(order, order[1:]):
            ra, rb = results.get(a, {}).get(split), results.get(b, {}).get(split)
            if not ra or not rb:
                continue
            ta, tb = ra["totals"], rb["totals"]
            if not ta[den] or not tb[den]:
                continue
            ci = difference_interval(ta[num], ta[den], tb[num], tb[den])
            rows.append({"a": a, "b": b, "split": split, "metric": metric,
                         "diff": ta[num] / ta[den] - tb[num] / tb[den], "ci95": ci, "holds": bool(ci[0] > 0)})
    return rows
