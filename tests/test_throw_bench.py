"""The throw bench (benchmarks/bench_throw.py): a grasp's throw replayed from one saved state."""

from __future__ import annotations

import pytest

from cgtl_lr.evaluation.throw_bench import ThrowBenchConfig, run_throw_bench


def test_a_reference_aimed_past_the_centre_is_thrown_faster_from_the_same_state_and_paired():
    result = run_throw_bench(ThrowBenchConfig(grasps=1, sweep=1, aim_beyond=0.015))
    assert result["grasps"] == 1
    grasp = result["per_grasp"][0]
    # the same flight 1.5 cm farther: a faster throw than the centre's, slower than 5 cm farther would need
    assert grasp["speeds"]["true_k_beyond"] > grasp["speeds"]["true_k"]
    assert grasp["speeds"]["true_k_beyond"] == pytest.approx(grasp["speeds"]["true_k"], rel=0.05)
    assert set(grasp["hits"]) == {"ideal", "true_k", "true_k_beyond"}  # no ARE-Net: no ltr
    pair = result["paired"]["true_k"]
    hits = grasp["hits"]
    assert pair == {"only_beyond": int(hits["true_k_beyond"] and not hits["true_k"]),
                    "only_centre": int(hits["true_k"] and not hits["true_k_beyond"])}
    assert result["true_k_beyond_tsr"] == float(hits["true_k_beyond"])
    assert "ltr" not in result["paired"]


def test_without_aim_beyond_the_bench_throws_the_references_alone_and_the_elevation_is_the_cells():
    result = run_throw_bench(ThrowBenchConfig(grasps=1, sweep=1))
    assert result["paired"] == {} and "true_k_beyond_tsr" not in result
    assert set(result["per_grasp"][0]["hits"]) == {"ideal", "true_k"}
    steeper = run_throw_bench(ThrowBenchConfig(grasps=1, sweep=1, elevation_deg=45.0))
    a, b = result["per_grasp"][0], steeper["per_grasp"][0]
    assert a["object"] == b["object"]  # the same grasp: the elevation changes the throw alone
    # the target lies below the release, so the cell's 31 degrees need less speed than 45
    assert a["ideal_speed"] < b["ideal_speed"]


class FixedSpeed:
    """A stand-in for a trained CGTL policy: it throws at a fixed speed."""

    def __init__(self, speed: float):
        self.speed = speed

    def reset(self, seed=None):
        pass

    def choose_throw(self, observation, grasp, geometry):
        from cgtl_lr.rollout.attempt import ThrowDecision

        return ThrowDecision(speed=self.speed, reference_speed=self.speed)


def test_a_rival_is_thrown_from_the_same_state_and_the_box_can_be_moved():
    near = run_throw_bench(ThrowBenchConfig(grasps=1, sweep=1))
    ideal = near["per_grasp"][0]["speeds"]["ideal"]
    result = run_throw_bench(ThrowBenchConfig(grasps=1, sweep=1), rivals={"ideal_again": FixedSpeed(ideal)})
    grasp = result["per_grasp"][0]
    # the same speed from the same saved state: the same landing
    assert grasp["hits"]["mtc_ideal_again"] == grasp["hits"]["ideal"]
    assert result["rivals"]["ideal_again"] == {"tsr": float(grasp["hits"]["ideal"]), "only_this": int(grasp["hits"]["ideal"]),
                                               "only_ltr_mtc": 0}  # no --cgtl: ltr_mtc hits nothing
    farther = run_throw_bench(ThrowBenchConfig(grasps=1, sweep=1, box_offset=(0.0, 0.1)))
    assert farther["box_offset"] == [0.0, 0.1]
    # the same grasp (the bin does not move), a box 10 cm farther: a faster drag-free throw
    assert farther["per_grasp"][0]["object"] == near["per_grasp"][0]["object"]
    assert farther["per_grasp"][0]["ideal_speed"] > ideal
