"""Record grasp-throw attempts from the simulated cell into a LeRobotDataset v3.0.

One episode is one bin session, one frame one attempt. Everything is written through
lerobot's own API (`LeRobotDataset.create`, `add_frame`, `save_episode`, `finalize`,
`LeRobotDataset.resume`, and `aggregate_datasets` for parallel shards).

Crash safety: every finished episode is closed on disk (`finalize`) before the next begins,
so a recording killed at any moment loses only the episode in progress; `--resume=true`
cleans up that episode's staging files and carries on. Episode e always uses the seed
derived from (--seed, e), so a resumed or sharded recording holds the same episodes as an
uninterrupted single-process one.
"""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.schema import CELL_FILE
from cgtl_lr.recorders.config import RecordConfig
from cgtl_lr.recorders.frames import attempt_frame, sim_truth_features
from cgtl_lr.recorders.journal import Journal

logger = logging.getLogger(__name__)

# Room one attempt takes on disk (videos, parquet and staging PNGs), measured with margin.
BYTES_PER_ATTEMPT = 400_000
MIN_FREE_BYTES = 50_000_000


class RecordingError(RuntimeError):
    """The recording cannot start or continue; the message says why and what to do."""


def quiet_video_encoders() -> None:
    """SVT-AV1, x265 and FFmpeg log every encoded file at info level; keep errors only."""
    os.environ.setdefault("SVT_LOG", "1")
    try:
        import datasets

        datasets.disable_progress_bars()  # one "Map" bar per saved episode otherwise
    except Exception:  # pragma: no cover
        pass
    try:
        import av.logging

        av.logging.set_level(av.logging.ERROR)
        av.logging.set_libav_level(av.logging.ERROR)  # also once lerobot restores FFmpeg's printer
    except Exception:  # pragma: no cover - logging only
        pass


def encoders(rgb_crf: int = 18):
    from lerobot.configs.video import DepthEncoderConfig, RGBEncoderConfig

    # No B-frames: lerobot's PyAV decoder stops once it passes the requested timestamp, and
    # a B-frame decoded after its successor would be missed (frames are attempts, all needed).
    return (
        RGBEncoderConfig(vcodec="h264", crf=rgb_crf, extra_options={"x264-params": "bframes=0:log-level=error"}),
        # Heights 0-0.3 m on 4096 linear levels (0.07 mm), HEVC lossless: exact to the level.
        DepthEncoderConfig(depth_min=0.0, depth_max=0.3, use_log=False,
                           extra_options={"x265-params": "lossless=1:bframes=0:open-gop=0:log-level=error"}),
    )


def episode_seed(seed: int, episode: int) -> int:
    """The seed of episode `episode` of a recording with --seed `seed` (stable, decorrelated)."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


@dataclass
class RecordSummary:
    root: str
    repo_id: str
    episodes: int
    frames: int
    grasp_success_rate: float
    throw_success_rate: float
    invalid_attempts: int
    seconds: float

    def describe(self) -> str:
        return (f"{self.episodes} episodes, {self.frames} attempts "
                f"(grasp success {100 * self.grasp_success_rate:.0f} %, throws into the target "
                f"{100 * self.throw_success_rate:.0f} % of throws, {self.invalid_attempts} invalid) "
                f"in {self.seconds:.0f} s")


# ------------------------------------------------------------------------- preflight
def check_writable(root: Path, expected_attempts: int) -> None:
    """Fail before the first attempt when the root cannot take the recording."""
    probe_dir = root if root.exists() else root.parent
    try:
        probe_dir.mkdir(parents=True, exist_ok=True)
        probe = probe_dir / f".cgtl_write_probe_{os.getpid()}"
        probe.write_bytes(b"cgtl")
        probe.unlink()
    except OSError as exc:
        raise RecordingError(
            f"dataset.root: cannot write to {probe_dir} ({exc.strerror or exc}); choose a "
            f"writable --dataset.root") from exc
    free = shutil.disk_usage(probe_dir).free
    needed = MIN_FREE_BYTES + expected_attempts * BYTES_PER_ATTEMPT
    if free < needed:
        raise RecordingError(
            f"dataset.root: {probe_dir} has {free / 1e6:.0f} MB free, the recording needs about "
            f"{needed / 1e6:.0f} MB ({expected_attempts} attempts); free some space or record "
            f"fewer episodes")


# ------------------------------------------------------------------------- one process
class ShardRecorder:
    """Records a list of episode ids into one LeRobotDataset (a shard or the final dataset)."""

    def __init__(self, cfg: RecordConfig, root: Path, repo_id: str, progress=None,
                 encoder_threads: int | None = None):
        self.cfg = cfg
        self.root = Path(root)
        self.repo_id = repo_id
        self.progress = progress  # callable(event: dict) or None
        self.encoder_threads = encoder_threads  # None: the codecs' own choice
        self.spec = S.load_spec()

    # The dataset on disk --------------------------------------------------------------
    def _features(self) -> dict:
        return self.spec.lerobot_features(include_sim=self.cfg.dataset.include_sim_truth)

    def _create(self):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        rgb, depth = encoders(self.cfg.dataset.rgb_crf)
        return LeRobotDataset.create(
            self.repo_id, fps=self.spec.fps, features=self._features(), root=self.root,
            robot_type=self.spec.robot_type, use_videos=True, rgb_encoder=rgb, depth_encoder=depth,
            video_backend=self.cfg.dataset.video_backend, encoder_threads=self.encoder_threads)

    def _resume(self):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        rgb, depth = encoders(self.cfg.dataset.rgb_crf)
        return LeRobotDataset.resume(self.repo_id, root=self.root, rgb_encoder=rgb,
                                     depth_encoder=depth, video_backend=self.cfg.dataset.video_backend,
                                     encoder_threads=self.encoder_threads)

    def recorded_episodes(self) -> int:
        """Finished episodes: those of the last checkpoint plus those in the journal."""
        journal = Journal(self.root)
        if journal.exists():
            return journal.state()["base_episodes"] + len(list(journal.path.glob("episode-*.npz")))
        info = self.root / "meta" / "info.json"
        return int(json.loads(info.read_text())["total_episodes"]) if info.exists() else 0

    def _open(self, journal: Journal):
        """The dataset, ready to append; after a crash, restored and replayed from the journal."""
        if journal.exists():
            base = journal.state()["base_episodes"]
            journal.restore_checkpoint()
            dataset = self._resume() if base > 0 else self._create()
            for _, frames in journal.episodes():
                self._write_episode(dataset, frames)
            return dataset
        info = self.root / "meta" / "info.json"
        base = int(json.loads(info.read_text())["total_episodes"]) if info.exists() else 0
        journal.begin(base)
        return self._resume() if base > 0 else self._create()

    @staticmethod
    def _write_episode(dataset, frames: list[dict]) -> None:
        for frame in frames:
            dataset.add_frame(frame)
        quiet_video_encoders()  # lerobot restores FFmpeg's chatty default after each file
        dataset.save_episode(parallel_encoding=False)

    def write_cell_description(self, env) -> None:
        """meta/cgtl_cell.json: camera models and box layout, so tools can draw on the images."""
        sim = env.sim
        cam = sim.landing_camera()
        geo = sim.renderer.heightmap_geometry
        box = sim.cell.box
        cell = {
            "landing_camera": {"position": cam.position.tolist(), "fovy_deg": cam.fovy_deg,
                               "width": cam.width, "height": cam.height, "looks": "down (-z)"},
            "heightmap": {"center": geo.center.tolist(), "inner_size": geo.inner_size,
                          "size": geo.size, "resolution": geo.resolution},
            "box": {"center": box.center.tolist(), "yaw": box.yaw, "rows": box.rows,
                    "columns": box.columns, "compartment_size": box.compartment_size,
                    "pitch": box.pitch, "floor_height": box.floor_height,
                    "compartment_centers": [box.compartment_center(i).tolist()
                                            for i in range(box.num_compartments)]},
            "release_angle_deg": self.cfg.scene.throw.elevation_deg,
        }
        path = self.root / CELL_FILE
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(cell, indent=1))

    def write_objects_table(self, pool) -> None:
        table = [{"id": i, "name": o.name, "family": o.family, "mass": o.mass,
                  "k_linear": o.aero.k_linear, "k_quadratic": o.aero.k_quadratic,
                  "center_of_mass": o.center_of_mass.tolist(), "spec_file": o.source}
                 for i, o in enumerate(pool)]
        path = self.root / S.OBJECTS_FILE
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(table, indent=1))

    # Recording --------------------------------------------------------------------------
    def record(self, episode_ids: list[int]) -> dict:
        """Record `episode_ids` (skipping those already on disk, in order)."""
        from cgtl_lr.policies.factory import make_policy
        from cgtl_lr.sim.env import GraspThrowEnv

        quiet_video_encoders()
        todo = episode_ids[self.recorded_episodes():]
        stats = {"episodes": 0, "frames": 0, "grasps": 0, "throws": 0, "hits": 0, "invalid": 0}
        if not todo:
            return stats
        cfg = self.cfg
        env = GraspThrowEnv(cfg.scene, max_attempts=cfg.episode.max_attempts)
        pool_names = [o.name for o in env.sim.object_pool]
        policy = make_policy(cfg.policy.type, cfg.policy.path, device=cfg.policy.device,
                             rotations=cfg.scene.grasp.rotations)
        journal = Journal(self.root)
        self.root.parent.mkdir(parents=True, exist_ok=True)
        dataset = self._open(journal)
        self.write_objects_table(env.sim.object_pool)
        since_checkpoint = 0
        try:
            for episode in todo:
                seed = episode_seed(cfg.seed, episode)
                policy.reset(seed)
                frames = self._episode(env, policy, seed, pool_names)
                if episode == todo[0]:
                    self.write_cell_description(env)
                journal.write_episode(episode, frames)  # durable before anything else
                self._write_episode(dataset, frames)
                for frame in frames:
                    stats["frames"] += 1
                    stats["grasps"] += bool(frame[S.GRASP_SUCCESS][0])
                    stats["throws"] += bool(frame[S.THROWN][0])
                    stats["hits"] += bool(frame[S.THROW_SUCCESS][0])
                    stats["invalid"] += not bool(frame[S.VALID][0])
                stats["episodes"] += 1
                if self.progress:
                    self.progress({"episode_done": episode})
                since_checkpoint += 1
                if since_checkpoint >= cfg.dataset.checkpoint_every and episode != todo[-1]:
                    dataset.finalize()  # checkpoint: the dataset on disk is whole again
                    journal.remove()
                    dataset = self._open(journal)  # a new journal, based on this checkpoint
                    since_checkpoint = 0
            dataset.finalize()
            journal.remove()
        finally:
            env.close()
        return stats

    def _episode(self, env, policy, seed: int, pool_names: list[str], on_attempt=None) -> list[dict]:
        """One bin session: attempts until the bin is empty or max_attempts.

        `on_attempt(frame)` runs after each attempt (online learning hooks in here).
        """
        from cgtl_lr.sim.rollout import run_attempt

        cfg = self.cfg
        obs, info = env.reset(seed=seed)
        sim = env.sim
        object_ids = [pool_names.index(o.name) for o in sim.cell.objects]
        release_angle = float(np.deg2rad(cfg.scene.throw.elevation_deg))
        frames: list[dict] = []
        box_view = sim.renderer.landing_view(sim.data, with_depth=False)
        while True:
            target, compartment = env.target.copy(), env.target_compartment
            seg = sim.observe(with_segmentation=True).segmentation.copy()
            step = run_attempt(env, policy, obs)
            decision, grasp, throw, throw_decision = step.decision, step.grasp, step.throw, step.throw_decision
            valid, obs_next = step.valid, step.next_observation
            terminated, truncated = step.terminated, step.truncated
            landing_before = throw.landing_before if throw is not None else box_view
            landing_after = throw.landing_after if throw is not None else box_view
            box_view = landing_after
            done = bool(terminated or truncated or not valid)
            frame = attempt_frame(
                color=obs["color"], height=obs["depth"][..., 0], landing_before=landing_before,
                landing_after=landing_after, target=target, target_compartment=compartment,
                decision=decision, grasp=grasp, throw_decision=throw_decision, throw=throw,
                release_angle=release_angle, reward_cfg=cfg.reward, done=done, valid=valid,
                task=self.spec.task)
            if cfg.dataset.include_sim_truth:
                frame.update(sim_truth_features(grasp=grasp, throw=throw, objects=sim.cell.objects,
                                                object_ids=object_ids, segmentation=seg,
                                                size=obs["color"].shape[0]))
            frames.append(frame)
            if on_attempt is not None:
                on_attempt(frame)
            if self.progress:
                self.progress({"attempt": True, "grasp": bool(frame[S.GRASP_SUCCESS][0]),
                               "thrown": bool(frame[S.THROWN][0]),
                               "hit": bool(frame[S.THROW_SUCCESS][0]),
                               "text": describe_attempt(len(frames) - 1, decision, grasp,
                                                        throw_decision, throw, compartment, valid)})
            if done or len(frames) >= cfg.episode.max_attempts:
                if not done:  # the policy kept asking for impossible grasps: end the session
                    frame[S.DONE] = np.array([True])
                return frames
            obs = obs_next


def describe_attempt(index: int, decision, grasp, throw_decision, throw, compartment: int,
                     valid: bool) -> str:
    """One line a person can read: what was grasped, how it was thrown, where it landed."""
    head = f"attempt {index:2d}: "
    if not valid:
        return head + "aborted (simulation unstable): not counted"
    if grasp is None or not grasp.success:
        return head + (f"grasp at pixel {tuple(int(x) for x in decision.pixel)}, "
                       f"{decision.rotation * 10} deg missed")
    name = grasp.truth.get("object_name") or "an object"
    text = head + f"grasped {name} ({1000 * grasp.mass:.0f} g measured)"
    if throw is None:
        return text
    speed = f"{throw.executed_speed:.2f} m/s" + (" (capped by the UR3's joint speeds)" if throw.overspeed else "")
    if throw.success:
        where = "in the target"
    elif throw.landing.detected:
        landed = throw.truth.get("detected_compartment", -1)
        where = f"in compartment {landed}" if landed >= 0 else "outside the box"
    else:
        where = "out of the box camera's view"
    error = f", {100 * throw.landing_error:.1f} cm from the target" if np.isfinite(throw.landing_error) else ""
    return text + f", threw at {speed} toward compartment {compartment}: landed {where}{error}"


# ------------------------------------------------------------------------- the command
class _Progress:
    """One tqdm bar over episodes, with attempts/s and running success rates."""

    def __init__(self, total: int, enabled: bool, initial: int = 0):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=initial, unit="episode", disable=not enabled,
                        dynamic_ncols=True, desc="recording")
        self.start = None  # the clock starts with the first attempt, not with the imports
        self.attempts = self.grasps = self.throws = self.hits = 0

    def __call__(self, event: dict) -> None:
        if event.get("attempt"):
            if self.start is None:
                self.start = time.perf_counter()
            self.attempts += 1
            self.grasps += event["grasp"]
            self.throws += event["thrown"]
            self.hits += event["hit"]
            elapsed = max(1e-6, time.perf_counter() - self.start)
            self.bar.set_postfix(attempts=self.attempts, per_s=f"{self.attempts / elapsed:.2f}",
                                 grasp=f"{100 * self.grasps / self.attempts:.0f}%",
                                 throw=f"{100 * self.hits / max(1, self.throws):.0f}%",
                                 refresh=False)
            self.bar.refresh()
        if "episode_done" in event:
            self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def _shard_worker(cfg: RecordConfig, shard_root: str, repo_id: str, episode_ids: list[int], queue,
                  threads: int) -> dict:
    # N workers share the cores: software GL, the video encoders and BLAS each get a share,
    # not a thread per core each (which would make N workers slower than one).
    for var in ("LP_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)
    import cgtl_lr  # noqa: F401  (GL backend in the fresh process)

    recorder = ShardRecorder(cfg, Path(shard_root), repo_id, progress=queue.put,
                             encoder_threads=threads)
    return recorder.record(episode_ids)


def _shard_root(root: Path, index: int) -> Path:
    return root.parent / f".{root.name}.shards" / f"shard-{index:02d}"


def record(cfg: RecordConfig, on_event=None) -> RecordSummary:
    """Record `cfg.dataset.num_episodes` bin sessions; returns what was written.

    `on_event(event)` receives each attempt (`text` describes it) and each saved episode
    instead of the progress bar.
    """
    cfg.validate()
    start = time.perf_counter()
    root = cfg.dataset.resolved_root().expanduser().resolve()
    if (root / "meta" / "info.json").exists() and not cfg.resume:
        raise RecordingError(
            f"dataset.root: {root} already holds a dataset; pass --resume=true to add the missing "
            f"episodes, or choose another --dataset.root (nothing was changed)")
    check_writable(root, cfg.dataset.num_episodes * cfg.episode.max_attempts)
    episode_ids = list(range(cfg.dataset.num_episodes))
    if cfg.workers == 1:
        recorder = ShardRecorder(cfg, root, cfg.dataset.repo_id)
        progress = _Progress(len(episode_ids), cfg.progress and on_event is None,
                             initial=min(len(episode_ids), recorder.recorded_episodes()))
        recorder.progress = on_event or progress
        try:
            recorder.record(episode_ids)
        finally:
            progress.close()
    else:
        _record_sharded(cfg, root, episode_ids, on_event)
    write_dataset_card(root, cfg.dataset.repo_id)
    summary_stats = dataset_statistics(root)
    return RecordSummary(str(root), cfg.dataset.repo_id, summary_stats["episodes"],
                         summary_stats["frames"], summary_stats["grasp_success_rate"],
                         summary_stats["throw_success_rate"], summary_stats["invalid"],
                         time.perf_counter() - start)


def _record_sharded(cfg: RecordConfig, root: Path, episode_ids: list[int], on_event=None) -> dict:
    """N processes, each into its own shard (episodes e with e % N == shard), then merged."""
    from lerobot.datasets.aggregate import aggregate_datasets

    if (root / "meta" / "info.json").exists():
        raise RecordingError(
            f"dataset.root: {root} holds a merged dataset already; resume a sharded recording "
            f"before its merge, or record the missing episodes with --workers=1")
    shards = [_shard_root(root, i) for i in range(cfg.workers)]
    assignments = [episode_ids[i::cfg.workers] for i in range(cfg.workers)]
    ctx = mp.get_context("spawn")  # a fresh process per worker: own GL context, own MuJoCo
    done = sum(ShardRecorder(cfg, s, cfg.dataset.repo_id).recorded_episodes() for s in shards)
    bar = _Progress(len(episode_ids), cfg.progress and on_event is None, initial=done)
    progress = on_event or bar
    with ctx.Manager() as manager, ctx.Pool(cfg.workers) as pool:
        queue = manager.Queue()
        threads = max(1, (os.cpu_count() or 1) // cfg.workers)
        jobs = [pool.apply_async(_shard_worker, (cfg, str(s), f"{cfg.dataset.repo_id}_shard{i}",
                                                 ids, queue, threads))
                for i, (s, ids) in enumerate(zip(shards, assignments)) if ids]
        while not all(j.ready() for j in jobs):
            while not queue.empty():
                progress(queue.get())
            time.sleep(0.05)
        while not queue.empty():
            progress(queue.get())
        results = [j.get() for j in jobs]  # re-raises a worker's error here
    bar.close()
    used = [s for s, ids in zip(shards, assignments) if ids]
    quiet_video_encoders()
    aggregate_datasets(repo_ids=[f"{cfg.dataset.repo_id}_shard{i}" for i in range(len(used))],
                       aggr_repo_id=cfg.dataset.repo_id, roots=used, aggr_root=root)
    for extra in (S.OBJECTS_FILE, CELL_FILE):  # our metadata, which aggregation does not know
        if (used[0] / extra).exists():
            shutil.copy(used[0] / extra, root / extra)
    shutil.rmtree(used[0].parent, ignore_errors=True)
    return {k: sum(r[k] for r in results) for k in results[0]}


def dataset_statistics(root: Path) -> dict:
    """Episodes, attempts and success rates of a recorded dataset, from its parquet data."""
    import pandas as pd

    files = sorted((Path(root) / "data").glob("chunk-*/file-*.parquet"))
    columns = [S.GRASP_SUCCESS, S.THROWN, S.THROW_SUCCESS, S.VALID, "episode_index"]
    frame = pd.concat([pd.read_parquet(f, columns=columns) for f in files]) if files else pd.DataFrame(columns=columns)
    valid = frame[frame[S.VALID].astype(bool)] if len(frame) else frame
    throws = int(valid[S.THROWN].astype(bool).sum()) if len(valid) else 0
    return {
        "episodes": int(frame["episode_index"].nunique()) if len(frame) else 0,
        "frames": len(frame),
        "grasp_success_rate": float(valid[S.GRASP_SUCCESS].astype(bool).mean()) if len(valid) else 0.0,
        "throw_success_rate": float(valid[S.THROW_SUCCESS].astype(bool).sum() / throws) if throws else 0.0,
        "invalid": int(len(frame) - len(valid)),
    }


def write_dataset_card(root: Path, repo_id: str, extra: str = "") -> Path:
    """README.md in the dataset: what every feature means and its unit (from the spec)."""
    from lerobot.datasets.io_utils import load_info
    from lerobot.datasets.utils import create_lerobot_dataset_card

    spec = S.load_spec()
    card = create_lerobot_dataset_card(
        tags=["cgtl", "grasp-throw", "ur3", "mujoco"], dataset_info=load_info(Path(root)),
        license="apache-2.0", dataset_description=card_description(spec, extra))
    path = Path(root) / "README.md"
    card.save(str(path))
    return path


def card_description(spec, extra: str = "") -> str:
    return (
        f"Grasp-and-throw attempts in the cgtl_lr format `{spec.name}` v{spec.version} "
        f"(collaborative grasp-throw learning, CGTL). One episode is one bin session, one frame "
        f"one attempt: grasp an object from the bin with a UR3 and throw it into the target "
        f"compartment of an eight-compartment box out of the arm's reach.\n\n"
        f"Positions are in the robot base frame (metres, z up). Features with source `sim` are "
        f"simulator ground truth that a real robot's dataset leaves out.\n\n{extra}"
        f"{spec.markdown_table()}\n")
