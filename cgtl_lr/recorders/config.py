"""Configuration of `cgtl-record` (draccus dataclasses, as in lerobot's own scripts).

    cgtl-record --dataset.repo_id=local/sim_seen --dataset.root=DIR --dataset.num_episodes=10 \
        --episode.max_attempts=30 --scene.num_objects=8 --scene.objects=seen \
        --policy.type=heuristic --seed=0 [--policy.path=CKPT] [--resume=true] [--workers=N] \
        [--executor=ray [--ray.address=auto|HOST:PORT]]

A YAML file under recorders/ can hold any of these (`--config_path=recorders/sim_seen.yaml`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from cgtl_lr.datasets.rewards import RewardConfig
from cgtl_lr.policies.factory import PolicyChoice
from cgtl_lr.sim.config import SceneConfig


@dataclass
class DatasetRecordConfig:
    repo_id: str = "local/sim_seen"
    root: str | None = None  # default: outputs/datasets/<repo_id>
    num_episodes: int = 10
    video_backend: str = "pyav"  # decoding backend when reading back (torchcodec needs system FFmpeg)
    rgb_crf: int = 18  # H.264 quality of the colour streams (lower is better)
    include_sim_truth: bool = True  # the sim.* ground-truth features
    checkpoint_every: int = 10  # episodes between full closes of the dataset (see journal.py)

    def resolved_root(self) -> Path:
        return Path(self.root) if self.root else Path("outputs") / "datasets" / self.repo_id


@dataclass
class EpisodeConfig:
    max_attempts: int = 30  # a bin session ends when the bin is empty or after this many


RecordPolicyConfig = PolicyChoice  # the name the recorder has always used

EXECUTORS = ("local", "ray")  # where the --workers shards run: local processes, or Ray tasks


@dataclass
class RayRecordConfig:
    """The Ray cluster the shards run on (`--executor=ray`; README: "Past one machine")."""

    address: str | None = None  # "auto" or HOST:PORT: join that cluster; unset: a local Ray instance
    cpus_per_task: int = 1  # CPUs each shard's task asks for (its simulator, encoders, torch threads)
    max_retries: int = 3  # runs of a task again after its worker or node died (it resumes its shard)


@dataclass
class RecordConfig:
    dataset: DatasetRecordConfig = field(default_factory=DatasetRecordConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    policy: RecordPolicyConfig = field(default_factory=RecordPolicyConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    seed: int = 0
    resume: bool = False
    workers: int = 1
    executor: str = "local"  # one of EXECUTORS
    ray: RayRecordConfig = field(default_factory=RayRecordConfig)
    progress: bool = True  # show a progress bar

    def validate(self) -> None:
        self.policy.validate()
        if self.dataset.num_episodes < 1:
            raise ValueError(f"dataset.num_episodes: expected an integer >= 1, got {self.dataset.num_episodes}")
        if self.episode.max_attempts < 1:
            raise ValueError(f"episode.max_attempts: expected an integer >= 1, got {self.episode.max_attempts}")
        if self.workers < 1:
            raise ValueError(f"workers: expected an integer >= 1, got {self.workers}")
        self.validate_executor()
        if self.scene.num_objects < 1:
            raise ValueError(f"scene.num_objects: expected an integer >= 1, got {self.scene.num_objects}")
        if "/" not in self.dataset.repo_id:
            raise ValueError(f"dataset.repo_id: expected 'namespace/name', got {self.dataset.repo_id!r}")

    def validate_executor(self) -> None:
        import importlib.util

        if self.executor not in EXECUTORS:
            raise ValueError(f"executor: expected one of {list(EXECUTORS)}, got {self.executor!r}")
        if self.executor != "ray":
            if self.ray.address is not None:
                raise ValueError(f"ray.address: only used with --executor=ray (the executor is "
                                 f"{self.executor!r}); add --executor=ray or leave --ray.address out")
            return
        if self.ray.cpus_per_task < 1:
            raise ValueError(f"ray.cpus_per_task: expected an integer >= 1, got {self.ray.cpus_per_task}")
        if self.ray.max_retries < 0:
            raise ValueError(f"ray.max_retries: expected an integer >= 0, got {self.ray.max_retries}")
        if importlib.util.find_spec("ray") is None:
            raise ValueError("executor: ray is not installed; install the cluster extra "
                             "(pip install -e '.[cluster]') or use --executor=local")
