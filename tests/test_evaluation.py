"""Evaluation: the paper's rates on hand-made outcomes, every split end to end, custom objects."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import pytest

from cgtl_lr.evaluation import Outcome, make_split, mean_std, rates, summarize
from cgtl_lr.evaluation.runner import EvalConfig, EvalPolicyConfig, EvalSettings, evaluate
from cgtl_lr.sim.config import SceneConfig


def _o(r, grasp, thrown=False, hit=False, valid=True, name="", err=math.nan):
    return Outcome(round=r, object=name if grasp else "", grasp_success=grasp, thrown=thrown,
                   throw_success=hit, valid=valid, landing_error=err)


HAND_MADE = [
    # round 0: 4 counted attempts, 3 grasps, 3 throws, 2 hits; one diverged attempt ignored
    _o(0, True, True, True, name="hex_nut", err=0.02),
    _o(0, True, True, False, name="hex_nut", err=0.12),
    _o(0, False),
    _o(0, True, True, True, name="sponge", err=0.03),
    _o(0, True, True, True, valid=False, name="sponge"),
    # round 1: two missed grasps: no throw, so no TSR for this round
    _o(1, False),
    _o(1, False),
]


def test_rates_follow_the_papers_equations():
    r0 = rates([o for o in HAND_MADE if o.round == 0])
    assert (r0["attempts"], r0["grasps"], r0["throws"], r0["hits"], r0["invalid"]) == (4, 3, 3, 2, 1)
    assert r0["gsr"] == pytest.approx(3 / 4)  # Eq. 16: M_g / N_g
    assert r0["tsr"] == pytest.approx(2 / 3)  # Eq. 17: M_T / M_a
    assert r0["cr"] == pytest.approx(2 / 4)  # Eq. 18: M_T / N_a
    r1 = rates([o for o in HAND_MADE if o.round == 1])
    assert r1["gsr"] == 0.0 and r1["cr"] == 0.0 and math.isnan(r1["tsr"])


def test_summary_means_and_sample_spreads_over_rounds():
    s = summarize(HAND_MADE)
    assert s["gsr"]["mean"] == pytest.approx(0.375)
    assert s["gsr"]["std"] == pytest.approx(math.sqrt(2) * 0.375)  # ddof=1 over (0.75, 0)
    assert s["tsr"] == {"mean": pytest.approx(2 / 3), "std": 0.0}  # the round without throws is skipped
    assert s["cr"]["mean"] == pytest.approx(0.25)
    assert s["per_object"]["hex_nut"]["throws"] == 2 and s["per_object"]["hex_nut"]["tsr"] == 0.5
    assert s["per_object"]["hex_nut"]["median_landing_error"] == pytest.approx(0.07)
    assert s["per_object"]["sponge"]["throws"] == 1  # its diverged attempt is not counted
    # The paper's spread convention: three rounds of 20 at 80, 85, 90 % read 85.0 % +- 5.0 %.
    assert mean_std([0.80, 0.85, 0.90]) == {"mean": pytest.approx(0.85), "std": pytest.approx(0.05)}
    assert math.isnan(mean_std([math.nan])["mean"])


def _thrown(target, landed, touchdown, rest, valid=True):
    return Outcome(round=0, object="hex_nut", grasp_success=True, thrown=True,
                   throw_success=landed == target, valid=valid, target_compartment=target,
                   landing_compartment=landed, touchdown_compartment=touchdown, rest_compartment=rest)


def test_the_simulators_truth_splits_the_throws_into_aim_bounce_and_detector():
    outcomes = [
        _thrown(2, 2, 2, 2),  # down in the target and rested there, seen there
        _thrown(2, 2, 2, 6),  # bounced out to 6, but the detector saw it in 2 (a false hit)
        _thrown(5, -1, 5, 5),  # rested in 5, the detector found nothing (a false miss)
        _thrown(1, 0, 0, 0),  # aimed at the wrong compartment
        _thrown(3, 3, 3, 3, valid=False),  # diverged: not counted
        _o(0, False),
    ]
    truth = summarize(outcomes)["throw_truth"]
    assert truth["throws"] == 4
    assert truth["touchdown_in_target"]["count"] == 3
    assert truth["rest_in_target"]["count"] == 2 and truth["rest_in_target"]["rate"] == 0.5
    assert truth["bounced_out"]["count"] == 1
    assert truth["detector_agrees"]["count"] == 2
    lo, hi = truth["rest_in_target"]["ci95"]
    assert lo < 0.5 < hi
    # without the truth (a real robot's evaluation) there is no such block
    assert "throw_truth" not in summarize(HAND_MADE)


def test_the_truth_says_which_way_misses_and_bounce_outs_went():
    def at(touchdown, rest, dxdy, rest_dxdy=(math.nan, math.nan)):
        return replace(_thrown(2, rest, touchdown, rest), touchdown_dx=dxdy[0], touchdown_dy=dxdy[1],
                       rest_dx=rest_dxdy[0], rest_dy=rest_dxdy[1])

    outcomes = [
        at(2, 2, (0.01, 0.02)),  # a hit
        at(6, 6, (0.00, 0.09)),  # long: came down in the compartment behind
        at(-1, -1, (0.00, -0.07)),  # short: on the near wall
        at(3, 3, (0.10, 0.01)),  # to a side
        at(2, -1, (0.01, 0.04), (0.02, 0.12)),  # down in the target, bounced out over the far wall
    ]
    truth = summarize(outcomes)["throw_truth"]
    assert truth["misses"] == {"long": 1, "short": 1, "side": 1, "unknown": 0}
    assert truth["bounce_outs"] == {"long": 1, "short": 0, "side": 0, "unknown": 0}
    assert truth["median_touchdown_offset"] == pytest.approx([0.01, 0.02])


def test_splits_move_the_box_and_swap_objects(tmp_path):
    assert make_split("seen").scene.box_offset == (0.0, 0.0)
    assert make_split("new_position").scene.box_offset == (0.0, 0.10)
    assert make_split("far_position").scene.box_offset == (0.0, 0.30)
    unseen = {o.name for o in make_split("unseen").objects}
    seen = {o.name for o in make_split("seen").objects}
    assert unseen and seen and not unseen & seen
    with pytest.raises(ValueError, match="eval.split: expected one of"):
        make_split("nowhere")
    with pytest.raises(ValueError, match="eval.objects"):
        make_split("custom")
    with pytest.raises(ValueError, match="only for --eval.split=custom"):
        make_split("seen", objects="unseen")


def _tiny(tmp_path, split, **settings):
    return EvalConfig(policy=EvalPolicyConfig(type="heuristic"),
                      eval=EvalSettings(split=split, rounds=2, attempts=3, **settings),
                      scene=SceneConfig(num_objects=3), output_dir=str(tmp_path / split),
                      seed=0, progress=False)


@pytest.mark.parametrize("split", ["seen", "unseen", "new_position", "far_position"])
def test_heuristic_evaluation_writes_valid_metrics(tmp_path, split):
    metrics = evaluate(_tiny(tmp_path, split))
    written = json.loads((tmp_path / split / "metrics.json").read_text())
    for name in ("gsr", "tsr", "cr"):
        assert set(written[name]) == {"mean", "std"}
    assert [r["attempts"] for r in written["per_round"]] == [3, 3]
    totals = written["totals"]
    assert totals["attempts"] == 6 and 0 <= totals["hits"] <= totals["throws"] <= totals["grasps"] <= 6
    assert written["gsr"]["mean"] == pytest.approx(
        sum(r["grasps"] / 3 for r in written["per_round"]) / 2)
    pool = set(written["objects"])
    assert set(written["per_object"]) <= pool
    expected_y = 0.70 + {"new_position": 0.10, "far_position": 0.30}.get(split, 0.0)
    assert written["box_center"][1] == pytest.approx(expected_y)
    lines = (tmp_path / split / "attempts.csv").read_text().strip().splitlines()
    assert len(lines) - 1 >= 6  # a header and one row an attempt (diverged ones too)
    assert (tmp_path / split / "per_object.png").stat().st_size > 1000
    assert metrics["split"] == split
    if totals["throws"]:  # the simulator's truth beside the detector's verdict
        truth = written["throw_truth"]
        assert truth["throws"] == totals["throws"]
        assert truth["bounced_out"]["count"] <= truth["touchdown_in_target"]["count"] <= truth["throws"]
        rows = [r for r in csv.DictReader((tmp_path / split / "attempts.csv").open()) if r["thrown"] == "True"]
        for r in rows:  # the touch-down's offset agrees with its compartment
            dx, dy = float(r["touchdown_dx"]), float(r["touchdown_dy"])
            inside = max(abs(dx), abs(dy)) < SceneConfig().box.compartment_size / 2
            assert inside == (r["touchdown_compartment"] == r["target_compartment"])
            assert abs(float(r["lever_forward"])) < 0.1  # the held centre's lever along the throw, m
            # what the policy asked for (v_r + v_c) is what the arm ran, unless it was over the UR3's limit
            request = max(float(r["reference_speed"]) + float(r["compensation_speed"]), 0.05)
            if r["overspeed"] == "True":
                assert float(r["speed"]) < request
            else:
                assert float(r["speed"]) == pytest.approx(request, abs=1e-6)
        assert (tmp_path / split / "landings.png").stat().st_size > 1000


def test_same_seed_same_metrics(tmp_path):
    a = evaluate(_tiny(tmp_path / "a", "seen"))
    b = evaluate(_tiny(tmp_path / "b", "seen"))
    assert a["per_round"] == b["per_round"] and a["per_object"].keys() == b["per_object"].keys()
    # same seed, same bytes; the wall clock lives beside the metrics
    for name in ("metrics.json", "attempts.csv"):
        assert (tmp_path / "a" / "seen" / name).read_bytes() == (tmp_path / "b" / "seen" / name).read_bytes(), name
    assert "seconds" not in a
    assert json.loads((tmp_path / "a" / "seen" / "timing.json").read_text())["seconds"] >= 0


def test_custom_split_loads_a_users_object_spec(tmp_path):
    spec = tmp_path / "my_part.yaml"
    spec.write_text(
        "name: my_part\nfamily: metal\ndescription: a user's steel cube, 30 mm\n"
        "parts:\n- shape: box\n  size: [0.03, 0.03, 0.03]\n  density: 7800\n"
        "friction: 0.5\naero: {k_linear: 0.02, k_quadratic: 0.002}\n")
    cfg = _tiny(tmp_path, "custom", objects=str(spec), box_offset=[0.05, 0.02])
    metrics = evaluate(cfg)
    assert metrics["objects"] == ["my_part"]
    assert metrics["box_center"] == pytest.approx([0.05, 0.72])
    assert set(metrics["per_object"]) <= {"my_part"}
    assert metrics["totals"]["grasps"] >= 1  # a lone cube in the bin: the heuristic picks it
    assert set(metrics["per_object"]) == {"my_part"}
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nparts: []\n")
    with pytest.raises(Exception, match="bad.yaml"):
        evaluate(_tiny(tmp_path, "custom", objects=str(bad)))


def test_eval_command_on_the_heuristic(tmp_path, capsys):
    from cgtl_lr.scripts.evaluate import main

    out = tmp_path / "cli"
    code = main(["--policy.type=heuristic", "--eval.split=unseen", "--eval.rounds=1",
                 "--eval.attempts=2", "--scene.num_objects=2", f"--output_dir={out}", "--seed=1",
                 "--progress=false"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "GSR" in printed and "TSR" in printed and "CR" in printed
    assert json.loads((out / "metrics.json").read_text())["split"] == "unseen"
    assert main(["--policy.type=heuristic", "--eval.split=moon", f"--output_dir={out}"]) == 2
    assert "eval.split: expected one of" in capsys.readouterr().err


def _fixed(gsr, tsr, cr, std=0.05):
    return {"gsr": {"mean": gsr, "std": std}, "tsr": {"mean": tsr, "std": std},
            "cr": {"mean": cr, "std": std}}


def test_bench_tables_in_the_papers_layout(tmp_path):
    from cgtl_lr.evaluation.tables import tsr_ordering, write_tables

    results = {
        "cgtl": {"seen": _fixed(0.85, 0.90, 0.765), "unseen": _fixed(0.8, 0.85, 0.68)},
        "cgtl_minus": {"seen": _fixed(0.85, 0.80, 0.68)},
        "g_ltr": {"seen": _fixed(0.85, 0.70, 0.595)},
        "g_ipe": {"seen": _fixed(0.85, 0.62, 0.527, std=0.1)},
        "cgtl_2": {"seen": _fixed(0.8, 0.75, 0.6)},
        "heuristic": {"seen": _fixed(0.68, 0.29, 0.2)},
    }
    md = write_tables(results, tmp_path, header="fixture").read_text()
    assert "### Table I" in md and "### Table IV" in md
    seen_rows = [l for l in md.split("### Table II")[0].splitlines() if l.startswith("| CGTL |")]
    assert seen_rows == ["| CGTL | 85.0 ± 5.0% | 90.0 ± 5.0% | 76.5 ± 5.0% | 85.0 ± 8.7% | 84.3 ± 4.7% | 71.7 ± 5.8% |"]
    assert "| RPGT | – | – | – | 85.0 ± 5.0% | 80.4 ± 4.6% | 68.3 ± 7.6% |" in md  # not run: paper only
    assert "| CGTL(2) | ✓ |  |  | 80.0 ± 5.0% | 75.0 ± 5.0% | 60.0 ± 5.0% | 78.3% | 76.6% | 60.0% |" in md
    assert "heuristic (no training)" in md
    import csv

    rows = list(csv.DictReader(open(tmp_path / "table_seen.csv")))
    cgtl = next(r for r in rows if r["method"] == "CGTL")
    assert float(cgtl["tsr_mean"]) == 90.0 and float(cgtl["paper_tsr_mean"]) == 84.3
    ordering = tsr_ordering(results, "seen")
    # 90 > 80 > 70 by more than 5 points; 70 vs 62 is less than G-IPE's 10-point spread.
    assert [p["holds"] for p in ordering["pairs"]] == [True, True, False] and ordering["holds"] is False
    assert tsr_ordering(results, "unseen")["holds"] is None  # not every method evaluated there


def test_rates_carry_wilson_intervals_and_orderings_newcombes():
    from cgtl_lr.evaluation.metrics import difference_interval, wilson_interval
    from cgtl_lr.evaluation.tables import ABLATION_TSR_ORDER, orderings

    lo, hi = wilson_interval(8, 10)  # by hand: (0.8 + 0.192) / 1.384 -/+ 0.6386 / 1.384
    assert (lo, hi) == (pytest.approx(0.4902, abs=1e-4), pytest.approx(0.9433, abs=1e-4))
    assert all(math.isnan(x) for x in wilson_interval(0, 0))  # no attempts, no interval
    d_lo, d_hi = difference_interval(45, 50, 30, 50)  # 0.9 - 0.6 = 0.3
    assert 0.13 < d_lo < 0.3 < d_hi < 0.45
    assert ABLATION_TSR_ORDER == ("cgtl", "cgtl_3", "cgtl_4", "cgtl_2", "cgtl_1")  # Table IV's TSR order

    def metrics(hits, throws):
        return {"totals": {"attempts": 60, "grasps": throws, "throws": throws, "hits": hits}}

    results = {"cgtl": {"seen": metrics(54, 60)}, "cgtl_minus": {"seen": metrics(36, 60)},
               "g_ltr": {"seen": metrics(34, 60)}}
    rows = orderings(results, ["seen"])
    assert [(r["a"], r["b"], r["holds"]) for r in rows] == [("cgtl", "cgtl_minus", True),
                                                            ("cgtl_minus", "g_ltr", False)]
    assert rows[0]["diff"] == pytest.approx(0.3) and rows[0]["ci95"][0] > 0


def test_bench_paper_end_to_end_on_a_tiny_budget(tiny_dataset, tmp_path):
    """Every stage of cgtl-bench-paper on one method and a budget of a few updates."""
    from cgtl_lr.evaluation.bench_paper import BenchPaperConfig, run_bench

    root, _ = tiny_dataset
    cfg = BenchPaperConfig(methods=["g_ipe", "g_ltr"], splits=["seen"], rounds=1, attempts=2,
                           output_dir=str(tmp_path / "bench"), dataset_repo_id="local/tiny",
                           dataset_root=str(root), grasp_offline_steps=2, offline_steps=2, online_attempts=2,
                           are_net_steps=1, progress=False)  # evaluations in 2 worker processes
    summary = run_bench(cfg)
    out = tmp_path / "bench"
    assert set(summary) == {"preset", "machine", "date", "minutes", "methods", "orderings"}  # one schema
    assert set(summary["methods"]) == {"heuristic", "g_ipe", "g_ltr"}
    assert set(summary["methods"]["g_ipe"]) == {"seen", "far_position"}  # the far study adds one
    rate = summary["methods"]["g_ipe"]["seen"]["gsr"]
    assert set(rate) == {"mean", "std", "ci95"} and rate["ci95"][0] <= rate["mean"] <= rate["ci95"][1]
    # the one pair evaluated, when both threw (2 attempts each: a method may grasp nothing)
    both_threw = all(summary["methods"][m]["seen"]["throws"] > 0 for m in ("g_ipe", "g_ltr"))
    assert [(r["a"], r["b"]) for r in summary["orderings"]] == ([("g_ltr", "g_ipe")] if both_threw else [])
    for method in ("g_ipe", "g_ltr"):
        for split in ("seen", "far_position"):
            written = json.loads((out / "methods" / method / f"eval_{split}" / "metrics.json").read_text())
            assert written["totals"]["attempts"] == 2 and written["policy_type"] == method
        # one G-Net pretrained offline for both (the same grasp reward), each method's run from it
        assert json.loads((out / "methods" / method / "train_config.json").read_text())["grasp_from"] == str(
            out / "shared" / "grasp_g_ipe" / "checkpoints" / "last")
    run = json.loads((out / "run.json").read_text())
    assert run["shared_gnets"] == {"grasp_g_ipe": ["g_ipe", "g_ltr"]}
    md = (out / "tables.md").read_text()
    assert "| G-IPE |" in md and "| CGTL | – | – | – |" in md
    for name in ("fig6_training_curves.png", "fig7_maps.png", "far_study.png"):
        assert (out / name).stat().st_size > 5000, name
    assert (out / "far_study.md").read_text().count("\n") == 5  # header, rule, heuristic, G-IPE, G-LTR
    again = run_bench(cfg)  # everything on disk: nothing is trained or evaluated again
    assert again["methods"] == summary["methods"]
    # a resumed bench adds its time to the sessions before it: minutes and each stage's seconds
    resumed = json.loads((out / "run.json").read_text())
    assert [s["minutes"] for s in resumed["sessions"]][:1] == [summary["minutes"]] and len(resumed["sessions"]) == 2
    assert resumed["sessions"][1]["minutes"] <= resumed["sessions"][0]["minutes"]
    assert again["minutes"] == pytest.approx(sum(s["minutes"] for s in resumed["sessions"]), abs=0.05)
    assert all(resumed["timings"][k] >= v for k, v in run["timings"].items())
    # runs on disk trained with other settings (a default changed since): refused, or redone
    method = out / "methods" / "g_ltr" / "train_config.json"
    older = json.loads(method.read_text())
    older["policy"]["compensation_range"] = 0.5
    del older["policy"]["reward"]["counterfactual_height"]  # from before the field existed
    method.write_text(json.dumps(older))
    with pytest.raises(ValueError, match=r"^\S*methods/g_ltr: trained with other settings than this bench's "
                                         r"\(policy.compensation_range, policy.reward.counterfactual_height\); "
                                         r"expected --retrain_changed=true"):
        run_bench(cfg)
    shared = out / "shared" / "grasp_g_ipe" / "train_config.json"
    shared.write_text(json.dumps({**json.loads(shared.read_text()), "offline_steps": 1}))
    redone = run_bench(replace(cfg, retrain_changed=True))
    for name in ("shared/grasp_g_ipe", "methods/g_ipe", "methods/g_ltr"):  # the G-Net's methods too
        aside = list((out / name).parent.glob((out / name).name + ".before-*"))
        assert len(aside) == 1 and (aside[0] / "train_config.json").is_file(), name
        assert json.loads((out / name / "train_config.json").read_text())["offline_steps"] == 2
    assert (aside[0] / "eval_seen" / "metrics.json").is_file()  # nothing recorded is lost
    assert set(redone["methods"]) == set(summary["methods"])


def test_a_bench_from_before_sessions_were_kept_counts_as_one_session(tmp_path):
    from cgtl_lr.evaluation.bench_paper import earlier_sessions

    assert earlier_sessions(tmp_path) == {"sessions": [], "timings": {}}  # a fresh run
    (tmp_path / "run.json").write_text(json.dumps({"timings": {"evaluations": 1361.3}}))
    (tmp_path / "summary.json").write_text(json.dumps({"date": "2026-12-24", "minutes": 81.4}))
    assert earlier_sessions(tmp_path) == {"sessions": [{"date": "2026-12-24", "minutes": 81.4}],
                                          "timings": {"evaluations": 1361.3}}


def test_the_far_studys_shift_is_a_welch_interval_that_can_hold_or_not():
    from scipy import stats

    import numpy as np

    from cgtl_lr.evaluation.metrics import mean_shift

    near = [0.010, 0.012, 0.008, 0.011, 0.009]
    far = [0.030, 0.034, 0.028, 0.031, 0.033]
    moved = mean_shift(near, far)
    assert moved["diff"] == pytest.approx(0.0312 - 0.010)
    t = stats.t.ppf(0.975, stats.ttest_ind(far, near, equal_var=False).df)
    se = np.sqrt(np.var(near, ddof=1) / 5 + np.var(far, ddof=1) / 5)
    assert moved["ci95"] == pytest.approx([moved["diff"] - t * se, moved["diff"] + t * se])
    assert moved["holds"]
    same = mean_shift(near, [0.011, 0.009, 0.012, 0.008, 0.010])
    assert same["ci95"][0] < 0 < same["ci95"][1] and not same["holds"]
    assert np.isnan(mean_shift([0.01], far)["diff"])  # one grasp near: no interval


def test_the_far_study_table_reads_each_methods_stick_grasps(tmp_path):
    """With grasps of stick-shaped objects near and far, the table has each method's offsets
    and the shift with its interval (a per-split offset list once shadowed the grasp offsets)."""
    from cgtl_lr.evaluation.figures import far_study, stick_objects

    stick = sorted(stick_objects())[0]

    def split(offset: float, grasps: int) -> dict:
        return {"per_object": {stick: {"grasps": grasps, "mean_grasp_offset_from_com": offset}},
                "tsr": {"mean": 0.5}}

    results = {"cgtl": {"seen": split(0.01, 5), "far_position": split(0.03, 5)}}
    offsets = {"cgtl": {"near": [0.010, 0.012, 0.008, 0.011, 0.009], "far": [0.030, 0.034, 0.028, 0.031, 0.033],
                        # signed: the held centre behind the release point near, ahead far
                        "near_ahead": [-0.01, -0.02, 0.0, -0.01, -0.01], "far_ahead": [0.02, 0.03, 0.02, 0.04, 0.03]}}
    far_study(results, tmp_path / "far.png", tmp_path / "far.md", offsets)
    row = (tmp_path / "far.md").read_text().splitlines()[2]
    assert row.startswith("| CGTL | 5 | 1.0 cm | 5 | 3.0 cm |"), row
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[6].startswith("+2.1 cm") and cells[6].endswith("(larger than its interval)"), cells
    assert cells[7:9] == ["-1.0 cm", "+2.8 cm"], cells
    assert cells[9].startswith("+3.8 cm") and cells[9].endswith("(larger than its interval)"), cells
    offsets["cgtl"]["far_ahead"] = [0.01, -0.03, 0.0, -0.02, 0.01]  # the same mix far as near
    far_study(results, tmp_path / "far.png", tmp_path / "far.md", offsets)
    assert (tmp_path / "far.md").read_text().splitlines()[2].endswith("(within its interval) |")
