"""`DatasetWriter`: a LeRobotDataset v3.0 written episode by episode, safe against a crash.

Everything goes through lerobot's own API (`LeRobotDataset.create`, `add_frame`,
`save_episode`, `finalize`, `LeRobotDataset.resume`). Each finished episode is first written
to a journal beside the dataset (recorders/journal.py), then into the dataset; every
`checkpoint_every` episodes the dataset is finalized (whole on disk) and the journal emptied.
Opening a dataset whose writer was killed restores its last checkpoint and replays the
journal, so a crash loses at most the episode in progress.

    writer = DatasetWriter(root, "local/sim_seen")
    with writer:                      # open: create, resume, or repair after a crash
        writer.write_episode(0, frames)
    # closed: finalized, journal removed
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from cgtl_lr.datasets import schema as S
from cgtl_lr.recorders.journal import Journal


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


class DatasetWriter:
    def __init__(self, root: str | Path, repo_id: str, *, rgb_crf: int = 18, video_backend: str = "pyav",
                 include_sim_truth: bool = True, checkpoint_every: int = 10,
                 encoder_threads: int | None = None):
        self.root = Path(root)
        self.repo_id = repo_id
        self.rgb_crf = rgb_crf
        self.video_backend = video_backend
        self.include_sim_truth = include_sim_truth
        self.checkpoint_every = checkpoint_every
        self.encoder_threads = encoder_threads  # None: the codecs' own choice
        self.spec = S.load_spec()
        self.journal = Journal(self.root)
        self._dataset = None
        self._since_checkpoint = 0

    # ------------------------------------------------------------------- state on disk
    def recorded_episodes(self) -> int:
        """Finished episodes: those of the last checkpoint plus those in the journal."""
        if self.journal.exists():
            return self.journal.state()["base_episodes"] + len(self.journal.episode_files())
        return self._checkpoint_episodes()

    def _checkpoint_episodes(self) -> int:
        info = self.root / "meta" / "info.json"
        return int(json.loads(info.read_text())["total_episodes"]) if info.exists() else 0

    def discard_journaled(self, first_episode: int) -> None:
        """Forget journaled episodes from `first_episode` on (they will be recorded again)."""
        for index, file in self.journal.indexed_episode_files():
            if index >= first_episode:
                file.unlink()

    # ------------------------------------------------------------------- open / close
    def open(self) -> "DatasetWriter":
        """Ready to append: created, resumed, or restored and replayed from the journal."""
        quiet_video_encoders()
        self.root.parent.mkdir(parents=True, exist_ok=True)
        if self.journal.exists():
            base = self.journal.state()["base_episodes"]
            self.journal.restore_checkpoint()
            self._dataset = self._resume() if base > 0 else self._create()
            for _, frames in self.journal.episodes():
                self._save(frames)
        else:
            base = self._checkpoint_episodes()
            self.journal.begin(base)
            self._dataset = self._resume() if base > 0 else self._create()
        self._since_checkpoint = 0
        return self

    def write_episode(self, index: int, frames: list[dict]) -> None:
        """Episode `index`: durable in the journal first, then in the dataset."""
        if self._dataset is None:
            raise RecordingError(f"{self.root}: open the writer before writing episodes")
        if self._since_checkpoint >= self.checkpoint_every:
            self.checkpoint()
        self.journal.write_episode(index, frames)
        self._save(frames)
        self._since_checkpoint += 1

    def checkpoint(self) -> None:
        """Make the dataset on disk whole again and start a new journal on it."""
        self._dataset.finalize()
        self.journal.remove()
        self.open()

    def finalize(self) -> None:
        """Close the dataset (whole on disk), drop the journal and LeRobot's empty staging folders."""
        if self._dataset is None:
            return
        self._dataset.finalize()
        self._dataset = None
        self.journal.remove()
        images = self.root / "images"
        if images.is_dir():  # per-frame PNG staging, emptied by save_episode
            for folder in sorted(images.rglob("*"), key=lambda p: len(p.parts), reverse=True):
                if folder.is_dir() and not any(folder.iterdir()):
                    folder.rmdir()
            if not any(images.iterdir()):
                images.rmdir()

    def __enter__(self) -> "DatasetWriter":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.finalize()

    # ------------------------------------------------------------------- metadata of ours
    def write_objects_table(self, pool) -> None:
        """meta/cgtl_objects.json: the object pool (sim.object_id indexes it)."""
        table = [{"id": i, "name": o.name, "family": o.family, "mass": o.mass,
                  "k_linear": o.aero.k_linear, "k_quadratic": o.aero.k_quadratic,
                  "center_of_mass": o.center_of_mass.tolist(), "spec_file": o.source}
                 for i, o in enumerate(pool)]
        self._write_json(S.OBJECTS_FILE, table)

    def write_cell_description(self, sim, release_angle_deg: float) -> None:
        """meta/cgtl_cell.json: camera models and box layout, so tools can draw on the images."""
        cam = sim.landing_camera()
        geo = sim.renderer.heightmap_geometry
        box = sim.cell.box
        self._write_json(S.CELL_FILE, {
            "landing_camera": {"position": cam.position.tolist(), "fovy_deg": cam.fovy_deg,
                               "width": cam.width, "height": cam.height, "looks": "down (-z)"},
            "heightmap": {"center": geo.center.tolist(), "inner_size": geo.inner_size,
                          "size": geo.size, "resolution": geo.resolution},
            "box": {"center": box.center.tolist(), "yaw": box.yaw, "rows": box.rows,
                    "columns": box.columns, "compartment_size": box.compartment_size,
                    "pitch": box.pitch, "floor_height": box.floor_height,
                    "compartment_centers": [box.compartment_center(i).tolist()
                                            for i in range(box.num_compartments)]},
            "release_angle_deg": release_angle_deg,
        })

    def _write_json(self, relative: Path, payload) -> None:
        path = self.root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(payload, indent=1))

    # ------------------------------------------------------------------- lerobot
    def _features(self) -> dict:
        return self.spec.lerobot_features(include_sim=self.include_sim_truth)

    def _create(self):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        rgb, depth = encoders(self.rgb_crf)
        return LeRobotDataset.create(
            self.repo_id, fps=self.spec.fps, features=self._features(), root=self.root,
            robot_type=self.spec.robot_type, use_videos=True, rgb_encoder=rgb, depth_encoder=depth,
            video_backend=self.video_backend, encoder_threads=self.encoder_threads)

    def _resume(self):
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        rgb, depth = encoders(self.rgb_crf)
        return LeRobotDataset.resume(self.repo_id, root=self.root, rgb_encoder=rgb,
                                     depth_encoder=depth, video_backend=self.video_backend,
                                     encoder_threads=self.encoder_threads)

    def _save(self, frames: list[dict]) -> None:
        for frame in frames:
            self._dataset.add_frame(frame)
        quiet_video_encoders()  # lerobot restores FFmpeg's chatty default after each file
        self._dataset.save_episode(parallel_encoding=False)
