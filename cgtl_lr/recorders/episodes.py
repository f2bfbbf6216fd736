"""Record bin sessions into one LeRobotDataset in this process (a shard, or the whole dataset).

Episode e always uses the seed derived from (--seed, e), so a resumed or sharded recording
holds exactly the episodes an uninterrupted single-process one would.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.recorders.frames import attempt_to_frame
from cgtl_lr.recorders.writer import DatasetWriter


def episode_seed(seed: int, episode: int) -> int:
    """The seed of episode `episode` of a recording with --seed `seed` (stable, decorrelated)."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


def make_writer(cfg: RecordConfig, root: Path, repo_id: str, encoder_threads: int | None = None,
                checkpoint_every: int | None = None) -> DatasetWriter:
    d = cfg.dataset
    return DatasetWriter(root, repo_id, rgb_crf=d.rgb_crf, video_backend=d.video_backend,
                         include_sim_truth=d.include_sim_truth,
                         checkpoint_every=checkpoint_every or d.checkpoint_every,
                         encoder_threads=encoder_threads)


def record_episodes(cfg: RecordConfig, root: Path, repo_id: str, episode_ids: list[int],
                    progress: Callable[[dict], None] | None = None,
                    encoder_threads: int | None = None) -> dict:
    """Record `episode_ids` (skipping those already on disk, in order); returns counts.

    `progress(event)` gets {"attempt": ..., "text": ...} after each attempt and
    {"episode_done": e} after each saved episode.
    """
    from cgtl_lr.policies.factory import make_policy
    from cgtl_lr.rollout import run_session
    from cgtl_lr.sim.env import GraspThrowEnv

    writer = make_writer(cfg, root, repo_id, encoder_threads)
    todo = episode_ids[writer.recorded_episodes():]
    stats = {"episodes": 0, "frames": 0, "grasps": 0, "throws": 0, "hits": 0, "invalid": 0}
    if not todo:
        return stats
    env = GraspThrowEnv(cfg.scene, max_attempts=cfg.episode.max_attempts)
    policy = make_policy(cfg.policy, rotations=cfg.scene.grasp.rotations)
    task = writer.spec.task

    def report(attempt) -> None:
        stats["frames"] += 1
        stats["grasps"] += attempt.valid and attempt.grasp_success
        stats["throws"] += attempt.thrown
        stats["hits"] += attempt.throw_success
        stats["invalid"] += not attempt.valid
        if progress:
            progress({"attempt": True, "grasp": attempt.valid and attempt.grasp_success,
                      "thrown": attempt.thrown, "hit": attempt.throw_success,
                      "text": attempt.describe(counter[0])})
        counter[0] += 1

    counter = [0]
    try:
        with writer:
            writer.write_objects_table(env.sim.object_pool)
            for episode in todo:
                seed = episode_seed(cfg.seed, episode)
                policy.reset(seed)
                counter[0] = 0
                attempts = run_session(env, policy, seed, capture=True, on_attempt=report)
                if episode == todo[0]:
                    writer.write_cell_description(env.sim, cfg.scene.throw.elevation_deg)
                writer.write_episode(episode, [
                    attempt_to_frame(a, reward=cfg.reward, task=task,
                                     include_truth=cfg.dataset.include_sim_truth) for a in attempts])
                stats["episodes"] += 1
                if progress:
                    progress({"episode_done": episode})
    finally:
        env.close()
    return stats
