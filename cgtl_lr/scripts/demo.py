"""The main job (`make run`): record a small simulated dataset end to end, and show it.

    cgtl-demo [--config_path=recorders/demo.yaml] [any cgtl-record flag, e.g. --seed=1]

Records the embedded default (2 bin sessions of 6 objects drawn from the seen set, with the
paper's heuristic policy) into outputs/datasets/local/sim_demo, printing each attempt's
outcome, then writes next to it: the first recorded throw filmed from its grasp until the
object rests in the box (throw.mp4: the episode replayed from its seed, which reproduces the
recorded attempt exactly), a picture of the cell at that throw (cell.png) and that attempt
drawn from the dataset (attempt.png), and says what the dataset holds. An existing demo
dataset is kept: the job resumes it, and says so when it is complete.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cgtl_lr  # noqa: F401  (GL backend, env registration)
from cgtl_lr.paths import config_root
from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.datasets.card import dataset_statistics
from cgtl_lr.recorders.recorder import RecordingError, record
from cgtl_lr.scripts._exit import exit_now
from cgtl_lr.scripts.flags import FlagError, parse_flags
from cgtl_lr.utils.figures import cell_overview
from cgtl_lr.utils.video import write_mp4

DEFAULT_CONFIG = Path("recorders") / "demo.yaml"


def first_throw(root: Path) -> tuple[int, int, int] | None:
    """(global index, episode, attempt in the episode) of the first recorded throw, or None."""
    import pandas as pd

    from cgtl_lr.datasets import schema as S

    for f in sorted((root / "data").rglob("*.parquet")):
        frame = pd.read_parquet(f, columns=["index", "episode_index", "frame_index", S.THROWN])
        thrown = frame[frame[S.THROWN].astype(bool)]
        if len(thrown):
            row = thrown.iloc[0]
            return int(row["index"]), int(row["episode_index"]), int(row["frame_index"])
    return None


def replay_throw(cfg: RecordConfig, episode: int, attempt: int, out: Path) -> dict:
    """Replay recorded episode `episode` from its seed (same bin, same decisions, same physics)
    and film attempt `attempt` from its grasp to the object at rest: throw.mp4 and cell.png.
    Returns the replayed attempt's landing, to compare with the recorded frame."""
    from cgtl_lr.policies.factory import make_policy
    from cgtl_lr.recorders.episodes import episode_seed
    from cgtl_lr.rollout import run_attempt
    from cgtl_lr.sim.env import GraspThrowEnv

    env = GraspThrowEnv(cfg.scene, max_attempts=cfg.episode.max_attempts)
    policy = make_policy(cfg.policy, rotations=cfg.scene.grasp.rotations)
    seed = episode_seed(cfg.seed, episode)
    policy.reset(seed)
    observation, _ = env.reset(seed=seed)
    sim = env.unwrapped.sim
    for _ in range(attempt):
        _, observation, _, _ = run_attempt(env, policy, observation)
    before = sim.observe()
    sim.start_video(fps=30)
    a, _, _, _ = run_attempt(env, policy, observation)
    write_mp4(sim.stop_video(), out / "throw.mp4", fps=30)
    t = a.throw_outcome
    cell_overview(sim.side_view(), before.color, before.height, a.landing_after, out / "cell.png",
                  landing_pixel=t.landing_pixel if t else None,
                  target_pixel=sim.landing_camera().project(a.target),
                  title=f"cgtl_lr: recorded attempt {attempt} of bin session {episode}, replayed from its seed")
    env.close()
    return {"landing_position": None if t is None else t.landing_position, "text": a.describe(attempt)}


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
          f"attempts (each bin holds {cfg.scene.num_objects} objects drawn from the "
          f"'{cfg.scene.objects}' set; policy {cfg.policy.type}, seed {cfg.seed}) into {root}")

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
    if summary.recorded_now == 0:
        print(f"the dataset already holds all {summary.episodes} bin sessions ({summary.frames} attempts): "
              f"nothing to record (nothing recorded is ever overwritten)")
    out = Path(summary.root).parent / f"{Path(summary.root).name}_views"
    out.mkdir(parents=True, exist_ok=True)
    from cgtl_lr.datasets.show import render_attempt
    from cgtl_lr.datasets.validate import summary_line, validate_dataset

    stats = dataset_statistics(Path(summary.root))
    throw = first_throw(Path(summary.root))
    if throw is not None:
        replayed = replay_throw(cfg, throw[1], throw[2], out)
        print(f"filmed the first recorded throw, replayed from its seed: {replayed['text']}")
    render_attempt(summary.root, 0 if throw is None else throw[0], out / "attempt.png",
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
