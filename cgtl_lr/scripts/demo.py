"""The main job on the embedded default: a short heuristic session in the simulated cell.

    cgtl-demo [--output_dir=outputs/demo] [--attempts=8] [--num_objects=6] [--seed=0]

Prints each attempt's outcome, writes a picture of the cell (`cell.png`) and a video of one
throw (`throw.mp4`) into the output directory.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import cgtl_lr  # noqa: F401  (GL backend, env registration)
from cgtl_lr.policies.scripted import HeuristicPolicy
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.simulator import GraspThrowSimulator
from cgtl_lr.utils.figures import cell_overview
from cgtl_lr.utils.video import write_mp4


def describe_throw(index: int, grasp, throw) -> str:
    name = grasp.truth.get("object_name", "?")
    landed = throw.truth["detected_compartment"]
    outcome = "in the target" if throw.success else (
        f"in compartment {landed}" if landed >= 0 else "outside the box")
    speed = f"{throw.executed_speed:.2f} m/s" + (" (slowed: over the UR3's speed)" if throw.overspeed else "")
    error = f", {100 * throw.landing_error:.1f} cm from the target" if np.isfinite(throw.landing_error) else ""
    return (f"attempt {index:2d}: grasped {name} ({1000 * grasp.mass:.0f} g measured), "
            f"threw at {speed} toward compartment {throw.target_compartment}: landed {outcome}{error}")


def run_session(output_dir: Path, attempts: int, num_objects: int, seed: int) -> dict:
    sim = GraspThrowSimulator(SceneConfig(num_objects=num_objects))
    sim.reset(seed=seed)
    policy = HeuristicPolicy(seed=seed)
    rng = np.random.default_rng(seed)
    output_dir.mkdir(parents=True, exist_ok=True)
    print(f"bin session: {', '.join(o.name for o in sim.cell.objects)}")
    stats = {"attempts": 0, "grasps": 0, "throws_in_target": 0}
    video_written = False
    last = None
    for index in range(1, attempts + 1):
        if sim.bin_empty:
            print("the bin is empty")
            break
        before = sim.observe()
        choice = policy.choose_grasp(before.height)
        grasp = sim.grasp(choice.pixel, choice.rotation)
        stats["attempts"] += 1
        if not grasp.success:
            print(f"attempt {index:2d}: grasp at pixel {choice.pixel}, rotation {choice.rotation * 10} deg missed")
            continue
        stats["grasps"] += 1
        compartment = int(rng.integers(sim.cell.box.num_compartments))
        target = sim.compartment_target(compartment)
        if not video_written:
            sim.start_video(fps=30)
        throw = sim.throw(target, policy.choose_speed(sim.throw_geometry(target), grasp.mass), compartment)
        if not video_written:
            write_mp4(sim.stop_video(), output_dir / "throw.mp4", fps=30)
            video_written = True
        stats["throws_in_target"] += throw.success
        print(describe_throw(index, grasp, throw))
        last = (before, throw)
    before = last[0] if last else sim.observe()
    landing = last[1].landing_after if last else sim.renderer.landing_view(sim.data, False)
    pixel = last[1].landing.pixel if last else None
    target_px = sim.landing_camera().project(last[1].target) if last else None
    cell_overview(sim.side_view(), before.color, before.height, landing, output_dir / "cell.png",
                  landing_pixel=pixel, target_pixel=target_px,
                  title="cgtl_lr simulated UR3 grasp-and-throw cell")
    return stats


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output_dir", type=Path, default=Path("outputs/demo"))
    parser.add_argument("--attempts", type=int, default=8)
    parser.add_argument("--num_objects", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    stats = run_session(args.output_dir, args.attempts, args.num_objects, args.seed)
    print(f"\n{stats['attempts']} attempts, {stats['grasps']} grasps, "
          f"{stats['throws_in_target']} throws into the target compartment")
    print(f"picture of the cell: {args.output_dir / 'cell.png'}")
    if (args.output_dir / "throw.mp4").exists():
        print(f"video of one throw:  {args.output_dir / 'throw.mp4'}")


if __name__ == "__main__":
    main()
