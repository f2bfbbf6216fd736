"""Attempts per second of the simulated cell in one process, and where the time goes.

    .venv/bin/python benchmarks/bench_sim.py [--attempts 60] [--objects 8] [--seed 0] [--paper-detector]

An attempt is a heuristic grasp plus, when it holds something, a throw with landing
detection, rendering included (heightmaps before/after the grasp, box images before/after
the throw). Bin resets are timed separately (they happen once per session, not per attempt).
Goal (issue 2): >= 5 attempts/s on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import platform
import time

import cgtl_lr  # noqa: F401
from cgtl_lr.physics import release_speed
from cgtl_lr.policies.scripted import HeuristicPolicy
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.simulator import GraspThrowSimulator


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--attempts", type=int, default=60)
    parser.add_argument("--objects", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--paper-detector", action="store_true",
                        help="the landing as the largest changed region (scene.throw.landing_follow=false) "
                             "and the burst of 0.6 s it had: what following the object costs")
    args = parser.parse_args()

    scene = SceneConfig(num_objects=args.objects)
    if args.paper_detector:
        scene.throw.landing_follow, scene.camera.burst_duration = False, 0.6
    sim = GraspThrowSimulator(scene)
    policy = HeuristicPolicy(seed=args.seed)
    reset_time, attempts, grasps, throws, hits, session = 0.0, 0, 0, 0, 0, 0
    attempt_time, missed_time, thrown_time = 0.0, 0.0, 0.0
    t = dict.fromkeys(sim.timing, 0.0)
    while attempts < args.attempts:
        start = time.perf_counter()
        sim.reset(seed=args.seed + session)
        reset_time += time.perf_counter() - start
        session += 1
        # A session ends when the bin is empty or the heuristic keeps failing on what is left.
        misses_in_a_row = 0
        while attempts < args.attempts and not sim.bin_empty and misses_in_a_row < 8:
            timers = dict(sim.timing)
            start = time.perf_counter()
            choice = policy.choose_grasp(sim.observe().height)
            grasp = sim.grasp(choice.pixel, choice.rotation)
            attempts += 1
            if grasp.success:
                grasps += 1
                target = sim.compartment_target(attempts % 8)
                geo = sim.throw_geometry(target)  # drag-free speed: PE-AD at k = 0
                speed = release_speed(geo["distance"], geo["height"], 1.0, 0.0, geo["elevation"])
                throw = sim.throw(target, speed, attempts % 8)
                throws += 1
                hits += throw.success
                misses_in_a_row = 0
            else:
                misses_in_a_row += 1
            elapsed = time.perf_counter() - start
            attempt_time += elapsed
            if grasp.success:
                thrown_time += elapsed
            else:
                missed_time += elapsed
            for key in t:  # resets simulate and render too: count the attempts' share only
                t[key] += sim.timing[key] - timers[key]
    python = attempt_time - sum(t.values())
    per_miss = missed_time / max(1, attempts - grasps)
    per_throw = thrown_time / max(1, grasps)
    print(f"machine              : {platform.processor() or platform.machine()}, "
          f"{__import__('os').cpu_count()} cores, python {platform.python_version()}")
    print(f"attempts             : {attempts} in {session} bin sessions "
          f"({grasps} grasped, {throws} thrown, {hits} into the target)")
    print(f"attempts/s           : {attempts / attempt_time:.2f}   (goal >= 5, one process; "
          f"grasp success {100 * grasps / attempts:.0f} %)")
    print(f"time per attempt     : {1000 * per_miss:.0f} ms missed grasp, "
          f"{1000 * per_throw:.0f} ms grasp + throw + landing")
    for share in (0.4, 0.85):
        rate = 1.0 / (share * per_throw + (1 - share) * per_miss)
        print(f"attempts/s at {100 * share:.0f} % GSR: {rate:.2f}")
    print(f"attempts/s, resets in: {attempts / (attempt_time + reset_time):.2f}   "
          f"({reset_time / session:.2f} s per bin reset)")
    for key in ("physics", "render", "planning"):
        print(f"time in {key:12s} : {100 * t[key] / attempt_time:5.1f} %")
    print(f"time in python       : {100 * python / attempt_time:5.1f} %  (policy, sensing, bookkeeping)")


if __name__ == "__main__":
    main()
