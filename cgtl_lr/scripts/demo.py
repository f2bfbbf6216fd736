"""The main job (`make run`): record a small simulated dataset end to end, and show it.

    cgtl-demo [--config_path=recorders/demo.yaml] [any cgtl-record flag, e.g. --seed=1]

Records the embedded default (2 bin sessions of the seen objects with the paper's heuristic
policy) into outputs/datasets/local/sim_demo, printing each attempt's outcome, then writes
next to it: a picture of the cell (cell.png), a video of one throw (throw.mp4) and one
recorded attempt drawn from the dataset (attempt.png), and says what the dataset holds.
An existing demo dataset is kept: the job resumes it (and has nothing to add when complete).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import cgtl_lr  # noqa: F401  (GL backend, env registration)
from cgtl_lr.paths import config_root
from cgtl_lr.policies.scripted import HeuristicPolicy
from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.datasets.card import dataset_statistics
from cgtl_lr.recorders.recorder import RecordingError, record
from cgtl_lr.scripts._exit import exit_now
from cgtl_lr.scripts.flags import FlagError, parse_flags
from cgtl_lr.sim.simulator import GraspThrowSimulator
from cgtl_lr.utils.figures import cell_overview
from cgtl_lr.utils.video import write_mp4

DEFAULT_CONFIG = Path("recorders") / "demo.yaml"


def picture_and_video(cfg: RecordConfig, out: Path) -> None:
    """cell.png and throw.mp4 from one heuristic grasp-throw in the demo's cell."""
    sim = GraspThrowSimulator(cfg.scene)
    sim.reset(seed=cfg.seed)
    policy = HeuristicPolicy(rotations=cfg.scene.grasp.rotations, seed=cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    before = sim.observe()
    for _ in range(6):  # a few tries to get something in the hand
        choice = policy.choose_grasp(sim.observe().height)
        grasp = sim.grasp(choice.pixel, choice.rotation)
        if grasp.success:
            break
    landing, pixel, target_px = sim.renderer.landing_view(sim.data, with_depth=False), None, None
    if grasp.success:
        compartment = int(rng.integers(sim.cell.box.num_compartments))
        target = sim.compartment_target(compartment)
        sim.start_video(fps=30)
        throw = sim.throw(target, policy.choose_speed(sim.throw_geometry(target), grasp.mass),
                          compartment)
        write_mp4(sim.stop_video(), out / "throw.mp4", fps=30)
        landing, pixel = throw.landing_after, throw.landing.pixel
        target_px = sim.landing_camera().project(target)
    cell_overview(sim.side_view(), before.color, before.height, landing, out / "cell.png",
                  landing_pixel=pixel, target_pixel=target_px,
                  title="cgtl_lr: the simulated UR3 grasp-and-throw cell")


def first_throw(root: Path) -> int:
    """Index of the first attempt that ended in a throw (0 if none did)."""
    import pandas as pd

    for f in sorted((root / "data").rglob("*.parquet")):
        frame = pd.read_parquet(f, columns=["index", "complementary_info.thrown"])
        thrown = frame[frame["complementary_info.thrown"].astype(bool)]
        if len(thrown):
            return int(thrown["index"].iloc[0])
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not any(a.startswith("--config_path") for a in argv):
        argv = [f"--config_path={config_root() / DEFAULT_CONFIG}", *argv]
    try:
        cfg = parse_flags(RecordConfig, argv)
    except FlagError as exc:
        print(f"cgtl-demo: {exc}", file=sys.stderr)
        return 2
    cfg.progress = False
    cfg.resume = True  # never lose (or redo) what an earlier run recorded
    root = cfg.dataset.resolved_root()
    print(f"recording {cfg.dataset.num_episodes} bin sessions of up to {cfg.episode.max_attempts} "
          f"attempts ({cfg.scene.num_objects} '{cfg.scene.objects}' objects, policy "
          f"{cfg.policy.type}, seed {cfg.seed}) into {root}")

    def show(event: dict) -> None:
        if event.get("text"):
            print("  " + event["text"], flush=True)
        if "episode_done" in event:
            print(f"bin session {event['episode_done']} saved", flush=True)

    try:
        summary = record(cfg, on_event=show)  # every attempt printed instead of a bar
    except RecordingError as exc:
        print(f"cgtl-demo: {exc}", file=sys.stderr)
        return 2
    out = Path(summary.root).parent / f"{Path(summary.root).name}_views"
    out.mkdir(parents=True, exist_ok=True)
    picture_and_video(cfg, out)
    from cgtl_lr.datasets.show import render_attempt
    from cgtl_lr.datasets.validate import summary_line, validate_dataset

    stats = dataset_statistics(Path(summary.root))
    render_attempt(summary.root, first_throw(Path(summary.root)), out / "attempt.png",
                   repo_id=cfg.dataset.repo_id)
    problems = validate_dataset(summary.root)
    print(f"\ndataset {cfg.dataset.repo_id} is in {summary.root}")
    print(f"it holds {summary_line(Path(summary.root))}: grasp success "
          f"{100 * stats['grasp_success_rate']:.0f} %, {100 * stats['throw_success_rate']:.0f} % "
          f"of throws into the target compartment")
    print("it satisfies the grasp-throw contract (datasets/specs/cgtl_grasp_throw.yaml)" if not problems
          else f"it has {len(problems)} contract problem(s): run cgtl-dataset validate")
    print(f"views: {out / 'cell.png'}, {out / 'throw.mp4'}, {out / 'attempt.png'}")
    print(f"next: cgtl-dataset show --repo-id {cfg.dataset.repo_id} --root {summary.root} --index 3")
    return 0 if not problems else 1


def entry_point() -> None:
    exit_now(main())


if __name__ == "__main__":
    entry_point()
