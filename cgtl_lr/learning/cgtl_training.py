"""Train a CGTL-family policy: ARE-Net first, then Double DQN offline, then online.

    1. ARE-Net: loaded from `policy.are_net_path`, or trained on the offline dataset.
    2. Offline phase: replay buffers from any dataset `cgtl-dataset validate` accepts (a real
       robot's too), each frame read back as an `Attempt`: every valid attempt is a grasp
       transition, every throw a throw transition, with the method's own rewards (Eqs. 14-15)
       and its own throw reference (a commanded speed becomes the compensation bin nearest
       speed - v_r; the same rule for the online attempts).
    3. Online phase: the policy acts in the simulator (epsilon-greedy), its attempts are
       recorded into a LeRobotDataset as they happen, and each attempt is followed by updates
       on batches mixing online and offline transitions (lerobot's OnlineOfflineMixer).

Checkpoints (`output_dir/checkpoints/last`) hold the policy (`save_pretrained`) and, beside it,
everything an exact resume needs: target networks, optimizers, schedulers, random states and
the online replay data. `--resume=true` continues from there to the same result as an
uninterrupted run with the same seed.

Under `accelerate launch` the run is data-parallel (learning/distributed.py): every process
trains on its own batches with gradients averaged, process 0 alone acts online, logs and
writes checkpoints.
"""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig

from cgtl_lr.datasets import schema as S
from cgtl_lr.datasets.loading import recorded_features
from cgtl_lr.learning.are_net import AreNetTrainConfig, DatasetRef, train_are_net
from cgtl_lr.learning.checkpoints import load_training_state, online_store_dir, save_checkpoint, set_rng_state
from cgtl_lr.learning.double_dqn import DoubleDQN, DoubleDQNConfig
from cgtl_lr.learning.logs import RoundLog, TrainLogger
from cgtl_lr.learning.counterfactual import counterfactual_rewards
from cgtl_lr.learning.distributed import Processes
from cgtl_lr.learning.replay import AgentBuffers
from cgtl_lr.learning.shared_start import load_grasp_agent, store_are_features
from cgtl_lr.recorders.frames import frame_to_attempt
from cgtl_lr.rollout.attempt import Attempt
from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.utils.jsonable import jsonable

logger = logging.getLogger(__name__)

# The features an attempt needs to become transitions (besides colour, depth and the mask):
# the throw's release and touch-down too, from which its counterfactual targets come.
FRAME_COLUMNS = [S.TARGET, S.MASS, S.ACTION, S.REFERENCE_SPEED, S.COMPENSATION_SPEED,
                 S.GRASP_SUCCESS, S.THROWN, S.THROW_SUCCESS, S.LANDING_ERROR, S.VALID, S.DONE,
                 S.EXECUTED_SPEED, S.OVERSPEED, S.RELEASE_POSITION, S.RELEASE_DISTANCE, S.RELEASE_HEIGHT,
                 S.RELEASE_ANGLE, S.TOUCHDOWN_DETECTED, S.TOUCHDOWN_POSITION]
LEVER_COLUMNS = [S.LEVER_OFFSET, S.LEVER_VELOCITY]  # (datasets recorded before 2026-12-22 lack them)


def frame_columns(root) -> list[str]:
    """FRAME_COLUMNS and those of LEVER_COLUMNS the dataset at `root` has."""
    return FRAME_COLUMNS + [k for k in LEVER_COLUMNS if k in recorded_features(root)]


# Nested configs whose defaults differ from their class's have their own class: draccus builds a
# partly overridden nested config (`--online.scene.objects=unseen`) from its class's defaults,
# so the values of a default factory would be lost.
@dataclass
class OnlineSceneConfig(SceneConfig):
    num_objects: int = 6  # objects in each online bin session


@dataclass
class AreNetFirstConfig(AreNetTrainConfig):
    """The ARE-Net trained on the offline data first, when policy.are_net_path is not given."""

    steps: int = 900  # 300 underfitted (README, "ARE-Net's k per object": LTR 77.8 -> 86.7 %)


@dataclass
class OnlineConfig:
    attempts: int = 200  # attempts in the simulator (whole bin sessions, so maybe a few more)
    round_attempts: int = 50  # the learner's success is logged (online_rounds.csv) every so many
    updates_per_attempt: int = 1
    online_ratio: float = 0.5  # share of each batch drawn from online transitions
    max_attempts_per_session: int = 15
    max_failures_in_a_row: int = 5  # a session ends after so many failed grasps in a row (0: never)
    scene: OnlineSceneConfig = field(default_factory=OnlineSceneConfig)
    dataset_repo_id: str = "local/cgtl_online"  # where the online attempts are recorded
    dataset_root: str | None = None  # default: <output_dir>/online_dataset


@dataclass
class CGTLTrainConfig:
    dataset: DatasetRef = field(default_factory=DatasetRef)  # the offline data (any valid dataset)
    output_dir: str | None = None  # default: outputs/train/<policy.type>
    algorithm: DoubleDQNConfig = field(default_factory=DoubleDQNConfig)
    offline_steps: int = 300
    # A checkpoint whose G-Net (its weights, target and optimizer state) this run starts from,
    # its offline grasp updates done: one G-Net pretrained offline once for the methods that
    # share its grasp reward (cgtl-bench-paper). The offline phase then trains the throw agent
    # alone (`offline_steps` throw updates; none without MTC-Net); online trains both.
    grasp_from: str | None = None
    # A file of ARE-Net's features of the offline data's states (written by the first run that
    # computes them, read by later runs with the same ARE-Net and data: cgtl-bench-paper's
    # methods share one); None: computed every run.
    are_features_cache: str | None = None
    online: OnlineConfig = field(default_factory=OnlineConfig)
    are_net: AreNetFirstConfig = field(default_factory=AreNetFirstConfig)
    checkpoint_every: int = 100  # offline updates between checkpoints (online: every session)
    log_every: int = 10
    seed: int = 0
    resume: bool = False
    progress: bool = True
    max_replay_attempts: int = 12000  # capacity of the replay buffers (attempts)

    def resolved_output_dir(self, policy_type: str) -> Path:
        return Path(self.output_dir) if self.output_dir else Path("outputs") / "train" / policy_type


@dataclass
class CGTLTrainPipeline(CGTLTrainConfig):
    """What `cgtl-train --config policies/cgtl.yaml [--policy.type=<method>]` parses: the
    training and the policy."""

    policy: PreTrainedConfig | None = None


# ----------------------------------------------------------------------------- data


def compensation_index(policy_cfg, speed: float, reference: float) -> int:
    """The bin of Q_t nearest to the commanded speed (minus the method's reference); -1 if the
    speed lies outside the bins (the transition cannot be expressed in this method's actions)."""
    values = np.asarray(policy_cfg.compensation_values())
    want = speed if policy_cfg.reference == "none" else speed - reference
    step = values[1] - values[0]
    i = int(np.argmin(np.abs(values - want)))
    return i if abs(values[i] - want) <= step / 2 + 1e-9 else -1


@dataclass
class MethodThrow:
    """A recorded throw in a method's actions (`method_throw`)."""

    channel: int = -1  # the Q_t channel of its commanded speed; -1 outside the bins
    counterfactual: np.ndarray | None = None  # the reward each channel would have earned
    object_k: float = float("nan")  # LTR's k of the thrown object (NaN without LTR)
    reference_reward: float = float("nan")  # r_t the method's v_r would have earned (NaN: unknown)


@torch.no_grad()
def method_throw(policy, attempt: Attempt, counterfactual: bool = True) -> MethodThrow:
    """A throw in this method's actions: its Q_t channel (the commanded speed minus the
    method's own reference v_r for that throw; -1 outside the bins), with `counterfactual` the
    reward each channel would have earned, LTR's k of the object, and the reward v_r alone
    would have earned where r_g asks for it (`RewardConfig.hindsight_throw`; one rule for
    recorded and online attempts)."""
    c = policy.config
    hindsight = c.reward.include_throw and c.reward.hindsight_throw and c.reference != "none"
    if not (attempt.thrown and (c.compensation or hindsight)):
        return MethodThrow()
    v_r, k = policy.throw_reference(attempt.throw_observation(), attempt.grasp, attempt.throw_geometry())
    reference_reward = float("nan")
    if hindsight:
        alone = counterfactual_rewards(attempt, [v_r], c.reward)
        reference_reward = float(alone[0]) if alone is not None else float("nan")
    if not c.compensation:
        return MethodThrow(object_k=k, reference_reward=reference_reward)
    channel = compensation_index(c, attempt.throw.speed, v_r)
    if not counterfactual:
        return MethodThrow(channel, None, k, reference_reward)
    values = np.asarray(c.compensation_values())
    speeds = values if c.reference == "none" else v_r + values
    return MethodThrow(channel, counterfactual_rewards(attempt, speeds, c.reward), k, reference_reward)


def method_compensation(policy, attempt: Attempt) -> int:
    """The Q_t channel of a throw in this method's actions (see `method_throw`)."""
    return method_throw(policy, attempt, counterfactual=False).channel


def throw_channels(policy, cfg: CGTLTrainConfig) -> int:
    """Q_t channels a throw transition carries targets for (0: the executed one only)."""
    counterfactual = cfg.algorithm.counterfactual_throws and cfg.algorithm.gamma_throw == 0
    return policy.config.compensation_bins if counterfactual and policy.config.compensation else 0


def offline_buffers(root: Path, policy, cfg: CGTLTrainConfig, device, seed: int | None = None) -> AgentBuffers:
    """Replay buffers from every valid attempt of the offline dataset, in recorded order,
    sampling with `seed` (default: the run's)."""
    from cgtl_lr.datasets.loading import load_attempts

    attempts = load_attempts(root, frame_columns(root), videos=[S.COLOR, S.DEPTH], images=[S.GRASP_MASK])
    n = len(attempts)
    channels = throw_channels(policy, cfg)
    buffers = AgentBuffers(max(n, 1), attempts.images[S.COLOR].shape[1], cfg.seed if seed is None else seed,
                           device, channels)
    rewards = policy.config.reward
    policy.eval()
    for r in range(n):
        attempt = frame_to_attempt(attempts.frame(r))
        throw = method_throw(policy, attempt, channels > 0)
        buffers.add_attempt(attempt, rewards, compensation=throw.channel, counterfactual=throw.counterfactual,
                            object_k=throw.object_k, throw_reward=throw.reference_reward)
    logger.info("offline replay: %d attempts, %d grasp and %d throw transitions (%.1f MB)",
                n, len(buffers.grasp), len(buffers.throw), buffers.store.nbytes / 1e6)
    return buffers


# ----------------------------------------------------------------------------- batches
class MixedBatches:
    """Iterator of {"grasp": batch, "throw": batch}, offline only or mixed with online data
    through lerobot's OnlineOfflineMixer."""

    def __init__(self, offline: AgentBuffers, online: AgentBuffers | None, cfg: CGTLTrainConfig,
                 learn_grasp_online: bool, learn_grasp: bool = True):
        from lerobot.rl.data_sources.data_mixer import OnlineOfflineMixer

        self.offline, self.online, self.cfg = offline, online, cfg
        self.learn_grasp_online = learn_grasp_online
        self.learn_grasp = learn_grasp  # False: throw batches only (grasp None)
        self.OnlineOfflineMixer = OnlineOfflineMixer

    def _sample(self, offline_buf, online_buf, use_online: bool, b: int):
        have_offline, have_online = len(offline_buf) > 0, online_buf is not None and len(online_buf) > 0
        if use_online and have_online and have_offline:
            mixer = self.OnlineOfflineMixer(online_buf, offline_buf, online_ratio=self.cfg.online.online_ratio)
            return mixer.sample(b)
        if use_online and have_online:
            return online_buf.sample(b)
        return offline_buf.sample(b) if have_offline else None

    def __iter__(self):
        return self

    def __next__(self) -> dict:
        on = self.online
        a = self.cfg.algorithm
        grasp = (self._sample(self.offline.grasp, on.grasp if on else None, self.learn_grasp_online,
                              a.grasp_batch_size) if self.learn_grasp else None)
        return {"grasp": grasp,
                "throw": self._sample(self.offline.throw, on.throw if on else None, True, a.batch_size)}


def _device_sample(buffer):
    """Route a TransitionBuffer's sample to its device (OnlineOfflineMixer passes none)."""
    original = buffer.sample
    buffer.sample = lambda batch_size, device=None: original(batch_size, device or buffer.device)


# ----------------------------------------------------------------------------- the pipeline
def prepare_are_net(cfg: CGTLTrainConfig, policy, out: Path, processes: Processes | None = None) -> None:
    """Fill the policy's ARE-Net: from its checkpoint, or trained here on the offline data."""
    from cgtl_lr.policies.are_net import AreNetConfig, AreNetPolicy

    if policy.are_net is None:
        return
    path = policy.config.are_net_path
    if not path:
        are_cfg = AreNetTrainConfig(**{**vars(cfg.are_net), "dataset": cfg.dataset,
                                       "output_dir": str(out / "are_net"), "seed": cfg.seed,
                                       "progress": cfg.progress})
        print("training ARE-Net first (no policy.are_net_path given)")
        train_are_net(are_cfg, AreNetConfig(backbone=policy.config.are_backbone,
                                            encoder_resolution=policy.config.are_encoder_resolution,
                                            device=policy.config.device), processes)
        path = str(out / "are_net" / "checkpoints" / "last")
    trained = AreNetPolicy.from_pretrained(path)
    if (trained.config.backbone, trained.config.encoder_resolution) != (
            policy.config.are_backbone, policy.config.are_encoder_resolution):
        raise ValueError(
            f"policy.are_net_path: {path} is a {trained.config.backbone} ARE-Net at "
            f"{trained.config.encoder_resolution} px; set policy.are_backbone and "
            f"policy.are_encoder_resolution to match")
    policy.are_net.load_state_dict(trained.state_dict())
    policy.config.are_net_path = str(path)


def train_cgtl(cfg: CGTLTrainConfig, policy_cfg, processes: Processes | None = None) -> dict:
    from tqdm.auto import tqdm

    from cgtl_lr.policies.cgtl import POLICY_CLASSES
    from cgtl_lr.recorders.episodes import episode_seed
    from cgtl_lr.recorders.frames import attempt_to_frame
    from cgtl_lr.recorders.writer import DatasetWriter
    from cgtl_lr.rollout import run_session
    from cgtl_lr.sim.env import GraspThrowEnv

    processes = processes or Processes()
    main = processes.is_main
    out = cfg.resolved_output_dir(policy_cfg.type)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_dir = out / "checkpoints" / "last"
    resuming = cfg.resume and (ckpt_dir / "training_state.pt").exists()
    processes.wait()  # every process has seen whether there is a checkpoint to resume
    torch.manual_seed(cfg.seed)  # the same initial weights in every process
    device = processes.device(policy_cfg.device)
    cls = POLICY_CLASSES[policy_cfg.type]
    if resuming:
        policy = cls.from_pretrained(str(ckpt_dir))
        policy.config.device = policy_cfg.device
    else:
        policy = cls(policy_cfg)
        prepare_are_net(cfg, policy, out, processes)
        if main:  # a fresh run's checkpoints start again: an earlier run's online replay chunks go
            shutil.rmtree(online_store_dir(out), ignore_errors=True)
    policy.to(device)
    policy.reset(cfg.seed)
    algo = DoubleDQN(policy, cfg.algorithm, processes)
    if cfg.grasp_from and not resuming:
        load_grasp_agent(cfg.grasp_from, policy, algo)
        print(f"G-Net from {cfg.grasp_from}: the offline phase trains the throw agent alone")
    if processes.count > 1:  # each process its own augmentations from here on
        torch.manual_seed(processes.seed(cfg.seed))
    rewards = policy.config.reward
    if main:
        (out / "train_config.json").write_text(json.dumps(jsonable(cfg), indent=1))

    root = cfg.dataset.resolved_root()
    print(f"offline data: {root}")
    offline = offline_buffers(root, policy, cfg, device, processes.seed(cfg.seed))
    store_are_features(offline, algo, cache=cfg.are_features_cache, source=str(root.resolve()))
    online = AgentBuffers(cfg.max_replay_attempts, offline.store.color.shape[1], processes.seed(cfg.seed + 10),
                          device, throw_channels(policy, cfg))
    for agent, b in (("grasp", offline.grasp), ("throw", offline.throw), ("grasp", online.grasp),
                     ("throw", online.throw)):
        _device_sample(b)
        b.next_states, b.state_keys = algo.bootstraps(agent), algo.state_keys(agent)
    progress = {"offline_steps": 0, "online_sessions": 0, "online_attempts": 0,
                "grasps": 0, "throw_hits": 0, "throws": 0}
    if resuming:
        state = load_training_state(ckpt_dir)
        algo.load_training_state(state["algorithm"])
        progress = state["progress"]
        if "online" in state:
            online.load_state(state["online"], online_store_dir(out))
            store_are_features(online, algo)
        set_rng_state(state, policy, [offline, online], processes.index)
        print(f"resuming from {ckpt_dir}: {progress['offline_steps']} offline updates, "
              f"{progress['online_sessions']} online sessions")
    log = TrainLogger(out, resuming, enabled=main)
    rounds = RoundLog(out, cfg.online.round_attempts, enabled=main)
    start = time.perf_counter()

    # ---- offline phase: Double DQN on the recorded attempts -----------------------------
    batches = MixedBatches(offline, None, cfg, learn_grasp_online=True, learn_grasp=not cfg.grasp_from)
    # With G-Net from `grasp_from` and no MTC-Net there is nothing to learn offline.
    offline_steps = 0 if cfg.grasp_from and policy.mtc is None else cfg.offline_steps
    if cfg.grasp_from and policy.mtc is not None and progress["offline_steps"] < offline_steps:
        # G-Net does not learn offline: its outputs at each throw's grasp, once a transition
        offline.throw.fill_grasp_windows(algo.grasp_windows)
    bar = tqdm(total=offline_steps, initial=progress["offline_steps"], desc=f"{policy.name} offline",
               disable=not (cfg.progress and main), dynamic_ncols=True)
    policy.train()
    while progress["offline_steps"] < offline_steps:
        stats = algo.update(batches)
        progress["offline_steps"] += 1
        bar.update(1)
        step = progress["offline_steps"]
        if step % cfg.log_every == 0 or step == offline_steps:
            logs = stats.to_log_dict()
            bar.set_postfix(grasp_loss=f"{logs.get('grasp_loss', 0):.3f}", throw_loss=f"{logs.get('throw_loss', 0):.3f}")
            log.log({"phase": "offline", "step": step, "attempts": 0,
                     "lr": algo.optimizers["grasp"].param_groups[0]["lr"], **logs})
        if step % cfg.checkpoint_every == 0 or step == offline_steps:
            save_checkpoint(out, policy, algo, progress, [offline, online], online, processes)
    bar.close()
    offline.throw.grasp_windows = None  # G-Net learns online

    # ---- online phase: act in the simulator, record, learn ------------------------------
    if cfg.online.attempts > progress["online_attempts"]:
        online_root = Path(cfg.online.dataset_root) if cfg.online.dataset_root else out / "online_dataset"
        # One journal for the whole phase: the dataset is made whole once, at the end.
        # Process 0 alone acts and records; the others learn from the attempts it shares.
        writer = DatasetWriter(online_root, cfg.online.dataset_repo_id, checkpoint_every=1_000_000) if main else None
        # Online sessions the training state does not know (a crash after recording one but
        # before its checkpoint) are dropped: data and learning stay in step.
        if main:
            writer.discard_journaled(progress["online_sessions"])
        env = GraspThrowEnv(cfg.online.scene, max_attempts=cfg.online.max_attempts_per_session) if main else None
        mixed = MixedBatches(offline, online, cfg, learn_grasp_online=policy_cfg.grasp_learning_online)
        bar = tqdm(total=cfg.online.attempts, initial=progress["online_attempts"], desc=f"{policy.name} online",
                   disable=not (cfg.progress and main), dynamic_ncols=True)

        def learn(attempt: Attempt) -> None:
            throw = method_throw(policy, attempt, throw_channels(policy, cfg) > 0)
            stored = online.store.size
            online.add_attempt(attempt, rewards, compensation=throw.channel, counterfactual=throw.counterfactual,
                               object_k=throw.object_k, learn_grasp=policy_cfg.grasp_learning_online)
            store_are_features(online, algo, start=stored)
            progress["online_attempts"] += 1
            progress["grasps"] += attempt.valid and attempt.grasp_success
            progress["throws"] += attempt.thrown
            progress["throw_hits"] += attempt.throw_success
            rounds.add(progress, attempt, policy.epsilon)
            policy.train()
            stats = None
            for _ in range(cfg.online.updates_per_attempt):
                stats = algo.update(mixed)
            policy.eval()  # the networks changed: the next decision computes afresh
            policy.epsilon = cfg.algorithm.epsilon(progress["online_attempts"])
            n = progress["online_attempts"]
            gsr = progress["grasps"] / n
            tsr = progress["throw_hits"] / max(1, progress["throws"])
            bar.update(1)
            bar.set_postfix(grasp=f"{100 * gsr:.0f}%", throw=f"{100 * tsr:.0f}%", eps=f"{policy.epsilon:.2f}")
            log.log({"phase": "online", "step": algo.updates, "attempts": n, "grasp_success": gsr,
                     "throw_success": tsr, "epsilon": policy.epsilon,
                     "lr": algo.optimizers["grasp"].param_groups[0]["lr"],
                     **(stats.to_log_dict() if stats else {})})

        try:
            with writer or contextlib.nullcontext():
                if main:
                    writer.write_objects_table(env.sim.object_pool)
                while progress["online_attempts"] < cfg.online.attempts:
                    session = progress["online_sessions"]
                    seed = episode_seed(cfg.seed + 1, session)
                    policy.epsilon = cfg.algorithm.epsilon(progress["online_attempts"])
                    policy.eval()
                    if main:
                        attempts = run_session(env, policy, seed, capture=True, on_attempt=processes.lead(learn),
                                               max_failures_in_a_row=cfg.online.max_failures_in_a_row)
                        processes.end_session()
                        writer.write_episode(session, [attempt_to_frame(a, reward=rewards, task=writer.spec.task)
                                                       for a in attempts])
                    else:
                        processes.follow(learn)
                    progress["online_sessions"] += 1
                    save_checkpoint(out, policy, algo, progress, [offline, online], online, processes)
        finally:
            bar.close()
            if env is not None:
                env.close()
    log.close()
    processes.wait()
    result = {"policy": policy.name, "offline_steps": progress["offline_steps"],
              "online_attempts": progress["online_attempts"], "online_sessions": progress["online_sessions"],
              "online_grasp_success": progress["grasps"] / max(1, progress["online_attempts"]),
              "online_throw_success": progress["throw_hits"] / max(1, progress["throws"]),
              "online_rounds": progress.get("rounds", []),
              "seconds": time.perf_counter() - start, "checkpoint": str(ckpt_dir)}
    if main:
        (out / "metrics.json").write_text(json.dumps(result, indent=1))
    return result
