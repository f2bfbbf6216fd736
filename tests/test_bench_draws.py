"""cgtl-bench-draws: several cgtl-bench-paper draws pooled into one set of tables and orderings."""

from __future__ import annotations

import json
import math

import pytest

from cgtl_lr.evaluation.bench_draws import BenchDrawsConfig, across_draws, pool_metrics, run_draws
from cgtl_lr.evaluation.metrics import difference_interval

from cli import assert_one_line_error, run_cli


def _metrics(attempts: int, grasps: int, hits: int, offset: float = 0.03) -> dict:
    """A metrics.json of one evaluation: `grasps` of `attempts` grasped and thrown, `hits` hit."""
    return {"gsr": {"mean": grasps / attempts, "std": 0.0}, "tsr": {"mean": hits / grasps, "std": 0.0},
            "cr": {"mean": hits / attempts, "std": 0.0},
            "totals": {"attempts": attempts, "grasps": grasps, "throws": grasps, "hits": hits, "invalid": 0},
            "per_object": {"marker": {"grasps": grasps, "throws": grasps, "hits": hits, "tsr": hits / grasps,
                                      "mean_grasp_offset_from_com": offset, "overspeed_throws": 0}}}


def _write_run(root, seed: int, hits: dict, preset: str = "reduced", grasps: int = 150):
    """A finished cgtl-bench-paper directory: seen-split evaluations, {method: hits of 150 throws}."""
    run = root / f"run{seed}"
    methods = {}
    for method, h in hits.items():
        metrics = _metrics(150, grasps, h)
        (run / "methods" / method / "eval_seen").mkdir(parents=True)
        (run / "methods" / method / "eval_seen" / "metrics.json").write_text(json.dumps(metrics))
        methods[method] = {"seen": {}}
    (run / "summary.json").write_text(json.dumps({"preset": preset, "machine": "test", "date": "2026-12-24",
                                                  "minutes": 40.0, "methods": methods, "orderings": []}))
    (run / "bench_config.json").write_text(json.dumps({"seed": seed, "preset": preset}))
    return run


def test_pooled_metrics_sum_the_counts_and_spread_over_the_draws():
    pooled = pool_metrics([_metrics(150, 120, 100, 0.02), _metrics(150, 100, 90, 0.05)])
    assert pooled["totals"]["attempts"] == 300 and pooled["totals"]["hits"] == 190
    assert pooled["tsr"]["mean"] == pytest.approx(190 / 220)
    assert pooled["gsr"]["std"] == pytest.approx(math.sqrt(2) * abs(120 / 150 - 100 / 150) / 2)
    row = pooled["per_object"]["marker"]
    assert row["grasps"] == 220 and row["mean_grasp_offset_from_com"] == pytest.approx((120 * 0.02 + 100 * 0.05) / 220)


def test_across_draws_is_students_t_over_the_draws_differences():
    lo, hi = across_draws([0.02, 0.06, 0.04])
    assert (lo + hi) / 2 == pytest.approx(0.04)
    assert (hi - lo) / 2 == pytest.approx(4.302653 * 0.02 / math.sqrt(3), rel=1e-5)  # t(0.975, 2 dof)
    assert all(math.isnan(x) for x in across_draws([0.05]))


def test_pooling_resolves_a_gap_that_no_single_draw_resolves(tmp_path):
    # 8 TSR points in every draw: within one draw's interval (150 throws a side), above zero pooled
    runs = [_write_run(tmp_path, seed, {"cgtl": 130, "cgtl_minus": 118}) for seed in (0, 1, 2)]
    for run in runs:
        single = difference_interval(130, 150, 118, 150)
        assert single[0] < 0 < single[1]
    summary = run_draws(BenchDrawsConfig(runs=[str(r) for r in runs], output_dir=str(tmp_path / "pooled")))
    assert set(summary) == {"preset", "machine", "date", "minutes", "methods", "orderings", "draws"}
    assert [d["seed"] for d in summary["draws"]] == [0, 1, 2] and summary["minutes"] == 120.0
    assert summary["methods"]["cgtl"]["seen"]["throws"] == 450
    (row,) = [r for r in summary["orderings"] if (r["a"], r["b"]) == ("cgtl", "cgtl_minus")]
    assert row["diff"] == pytest.approx(12 / 150)
    assert row["ci95"] == pytest.approx(difference_interval(390, 450, 354, 450))
    assert row["holds"] and row["every_draw"]
    assert [d["holds"] for d in row["draws"]] == [False] * 3
    assert (tmp_path / "pooled" / "orderings.png").stat().st_size > 0
    assert "std over draws" in (tmp_path / "pooled" / "tables.md").read_text()


def test_a_gap_that_changes_sign_between_draws_is_not_every_draw(tmp_path):
    runs = [_write_run(tmp_path, 0, {"cgtl": 140, "cgtl_minus": 110}),
            _write_run(tmp_path, 1, {"cgtl": 115, "cgtl_minus": 125})]
    summary = run_draws(BenchDrawsConfig(runs=[str(r) for r in runs], output_dir=str(tmp_path / "pooled")))
    (row,) = [r for r in summary["orderings"] if (r["a"], r["b"]) == ("cgtl", "cgtl_minus")]
    assert not row["every_draw"] and row["ci95_across_draws"][0] < 0


@pytest.mark.parametrize("case, named", [
    ("missing", ["--runs", "summary.json"]),
    ("same_seed", ["--runs", "seed [0]"]),
    ("presets", ["--runs", "one preset"]),
])
def test_draws_that_cannot_pool_are_one_line_naming_the_flag(tmp_path, capsys, case, named):
    from cgtl_lr.scripts.bench_draws import main

    a = _write_run(tmp_path, 0, {"cgtl": 130})
    if case == "missing":
        b = tmp_path / "not_a_run"
        b.mkdir()
    elif case == "same_seed":
        b = tmp_path / "copy"
        b.mkdir()
        for name in ("summary.json", "bench_config.json"):
            (b / name).write_text((a / name).read_text())
        (b / "methods").symlink_to(a / "methods")
    else:
        b = _write_run(tmp_path, 1, {"cgtl": 130}, preset="full")
    assert main([f"--runs=[{a},{b}]", f"--output_dir={tmp_path / 'out'}"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("cgtl-bench-draws: ") and all(n in line for n in named), line


def test_the_command_refuses_a_directory_that_is_not_a_run_without_a_traceback(tmp_path):
    a = _write_run(tmp_path, 0, {"cgtl": 130})
    out = run_cli("cgtl-bench-draws", f"--runs=[{a},{tmp_path}]", f"--output_dir={tmp_path / 'out'}", timeout=120)
    assert_one_line_error(out, "cgtl-bench-draws", "--runs", str(tmp_path), "summary.json")


def test_cross_evaluation_puts_every_checkpoint_on_every_draws_scenes(tmp_path, monkeypatch):
    import cgtl_lr.evaluation.bench_paper as bench_paper
    from scipy.stats import chi2_contingency

    runs = [_write_run(tmp_path, seed, {"cgtl": 100 + seed}) for seed in (0, 1, 2)]
    for run in runs:
        (run / "methods" / "cgtl" / "checkpoints" / "last").mkdir(parents=True)
        config = json.loads((run / "bench_config.json").read_text())
        (run / "bench_config.json").write_text(json.dumps({**config, "rounds": 3, "attempts": 50,
                                                           "budget": {"device": "cpu"}}))
    calls = []

    def fake_evaluate(method, checkpoint, split, cfg, budget, out):  # hits: 10 x trained seed + scene seed
        trained = int(str(checkpoint).split("/run")[1].split("/")[0])
        calls.append((trained, cfg.seed, split, cfg.rounds, cfg.attempts))
        return _metrics(150, 150, 100 + 10 * trained + cfg.seed)

    monkeypatch.setattr(bench_paper, "evaluate_method", fake_evaluate)
    summary = run_draws(BenchDrawsConfig(runs=[str(r) for r in runs], output_dir=str(tmp_path / "pooled"),
                                         cross=["cgtl"], eval_workers=1))
    assert sorted(calls) == [(t, s, "seen", 3, 50) for t in range(3) for s in range(3) if t != s]
    cross = summary["cross"]["cgtl"]
    hits = [[c["hits"] for c in row] for row in cross["cells"]]
    assert hits == [[100 + t if t == s else 100 + 10 * t + s for s in range(3)] for t in range(3)]  # own: the run's
    flat = [(h, 150 - h) for row in hits for h in row]
    assert cross["chi2"]["cells"]["p"] == pytest.approx(chi2_contingency(flat)[1])
    assert cross["all"]["throws"] == 9 * 150
    assert "| seed 2 |" in (tmp_path / "pooled" / "cross_cgtl.md").read_text()


def test_an_unknown_cross_method_names_the_flag(tmp_path):
    runs = [_write_run(tmp_path, seed, {"cgtl": 120}) for seed in (0, 1)]
    with pytest.raises(ValueError, match=r"^--cross: expected method names from .*'cgtl'.*got \['cgtl_5'\]"):
        run_draws(BenchDrawsConfig(runs=[str(r) for r in runs], output_dir=str(tmp_path / "o"), cross=["cgtl_5"]))
