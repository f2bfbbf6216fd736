"""Train a CGTL-family policy: ARE-Net first, then Double DQN offline, then online.

    1. ARE-Net: loaded from `policy.are_net_path`, or trained on the offline dataset.
    2. Offline phase: replay buffers from any dataset `cgtl-dataset validate` accepts (a real
       robot's too): every valid attempt is a grasp transition, every throw a throw
       transition, with the method's own rewards (Eqs. 14-15) and its own throw reference
       (a recorded speed becomes the compensation bin nearest speed - v_r).
    3. Online phase: the policy acts in the simulator (epsilon-greedy), its attempts are
       recorded into a LeRobotDataset as they happen, and each attempt is followed by updates
       on batches mixing online and offline transitions (lerobot's OnlineOfflineMixer).

Checkpoints (`output_dir/checkpoints/last`) hold the policy (`save_pretrained`) and, beside it,
everything an exact resume needs: target networks, optimizers, schedulers, random states and
the online replay data. `--resume=true` continues from there to the same result as an
uninterrupted run with the same seed.
"""

from __future__ import annotations

import csv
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
from cgtl_lr.datasets.rewards import grasp_reward, throw_performance
from cgtl_lr.learning.are_net import AreNetTrainConfig, DatasetRef, train_are_net
from cgtl_lr.learning.double_dqn import DoubleDQN, DoubleDQNConfig
from cgtl_lr.learning.replay import AttemptStore, TransitionBuffer
from cgtl_lr.physics import release_speed
from cgtl_lr.sim.config import SceneConfig

logger = logging.getLogger(__name__)

FRAME_COLUMNS = [S.TARGET, S.MASS, S.ACTION, S.REFERENCE_SPEED, S.COMPENSATION_SPEED,
                 S.GRASP_SUCCESS, S.THROWN, S.LANDING_ERROR, S.VALID, S.DONE,
                 "complementary_info.executed_speed", "complementary_info.release_distance",
                 "complementary_info.release_height", "complementary_info.release_angle"]


# Nested configs whose defaults differ from their class's have their own class: draccus builds a
# partly overridden nested config (`--online.scene.objects=unseen`) from its class's defaults,
# so the values of a default factory would be lost.
@dataclass
class OnlineSceneConfig(SceneConfig):
    num_objects: int = 6  # objects in each online bin session


@dataclass
class AreNetFirstConfig(AreNetTrainConfig):
    """The ARE-Net trained on the offline data first, when policy.are_net_path is not given."""

    steps: int = 300


@dataclass
class OnlineConfig:
    attempts: int = 200  # attempts in the simulator (whole bin sessions, so maybe a few more)
    updates_per_attempt: int = 1
    online_ratio: float = 0.5  # share of each batch drawn from online transitions
    max_attempts_per_session: int = 15
    scene: OnlineSceneConfig = field(default_factory=OnlineSceneConfig)
    dataset_repo_id: str = "local/cgtl_online"  # where the online attempts are recorded
    dataset_root: str | None = None  # default: <output_dir>/online_dataset


@dataclass
class CGTLTrainConfig:
    dataset: DatasetRef = field(default_factory=DatasetRef)  # the offline data (any valid dataset)
    output_dir: str | None = None  # default: outputs/train/<policy.type>
    algorithm: DoubleDQNConfig = field(default_factory=DoubleDQNConfig)
    offline_steps: int = 300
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
class AgentBuffers:
    """An attempt store with its grasp and throw transitions (one per data source)."""

    def __init__(self, capacity: int, size: int, seed: int, device):
        self.store = AttemptStore(capacity, size)
        self.grasp = TransitionBuffer(self.store, capacity, seed)
        self.throw = TransitionBuffer(self.store, capacity, seed + 1)
        self.grasp.device = self.throw.device = device
        self._last_grasp_row: int | None = None

    def add_attempt(self, a: dict, policy_cfg, *, learn_grasp: bool = True) -> None:
        """One attempt (the features of one frame) as transitions with the method's rewards."""
        if not a["valid"]:
            self._last_grasp_row = None
            return
        i = self.store.add(a["color"], a["depth"], a["target"], a["mass"], a.get("mask"))
        if self._last_grasp_row is not None:  # the previous attempt of this session leads here
            self.grasp.set_next_state(self._last_grasp_row, i)
            self._last_grasp_row = None
        r_t = throw_performance(a["landing_error"], policy_cfg.reward) if a["thrown"] else 0.0
        r_g = grasp_reward(a["grasp_success"], r_t, policy_cfg.reward)
        u, v, rotation = int(a["action"][0]), int(a["action"][1]), int(a["action"][2])
        if learn_grasp:
            self.grasp.add(i, (rotation, v, u), r_g, -1, bool(a["done"]))
            if not a["done"]:
                self._last_grasp_row = self.grasp.size - 1
        if a["thrown"] and a.get("compensation_index", -1) >= 0:
            self.throw.add(i, (a["compensation_index"], v, u), r_t, -1, True)


def compensation_index(policy_cfg, speed: float, reference: float) -> int:
    """The bin of Q_t nearest to the recorded speed (minus the method's reference); -1 if the
    speed lies outside the bins (the transition cannot be expressed in this method's actions)."""
    values = np.asarray(policy_cfg.compensation_values())
    want = speed if policy_cfg.reference == "none" else speed - reference
    step = values[1] - values[0]
    i = int(np.argmin(np.abs(values - want)))
    return i if abs(values[i] - want) <= step / 2 + 1e-9 else -1


def method_reference(policy, color, depth, target, mass, mask, pixel, geometry) -> float:
    """v_r of the method for one recorded attempt (batch of one)."""
    cfg = policy.config
    if cfg.reference == "none":
        return 0.0
    if cfg.reference == "ipe":
        return float(release_speed(geometry["distance"], geometry["height"], 1.0, 0.0, geometry["elevation"]))
    obs = {"color": color, "depth": depth[..., None] if depth.ndim == 2 else depth,
           "target": target, "mass": np.array([mass]), "grasp_mask": mask}
    policy._cache = None
    return policy.reference_speed(obs, _Grasp(pixel), geometry)


class _Grasp:
    def __init__(self, pixel):
        self.pixel = (int(pixel[0]), int(pixel[1]))


def offline_buffers(root: Path, policy, cfg: CGTLTrainConfig, device) -> AgentBuffers:
    """Replay buffers from every valid attempt of the offline dataset, in recorded order."""
    from cgtl_lr.datasets.loading import load_attempts

    attempts = load_attempts(root, FRAME_COLUMNS, videos=[S.COLOR, S.DEPTH], images=[S.GRASP_MASK])
    n = len(attempts)
    buffers = AgentBuffers(max(n, 1), attempts.images[S.COLOR].shape[1], cfg.seed, device)
    c = attempts.columns
    policy.eval()
    for r in range(n):
        thrown = bool(np.asarray(c[S.THROWN][r]).reshape(-1)[0])
        action = np.asarray(c[S.ACTION][r], float)
        a = {"color": attempts.images[S.COLOR][r], "depth": attempts.images[S.DEPTH][r].astype(np.float32),
             "target": c[S.TARGET][r], "mass": float(np.asarray(c[S.MASS][r]).reshape(-1)[0]),
             "mask": attempts.images[S.GRASP_MASK][r], "action": action,
             "valid": bool(np.asarray(c[S.VALID][r]).reshape(-1)[0]),
             "grasp_success": bool(np.asarray(c[S.GRASP_SUCCESS][r]).reshape(-1)[0]),
             "thrown": thrown, "done": bool(np.asarray(c[S.DONE][r]).reshape(-1)[0]),
             "landing_error": float(np.asarray(c[S.LANDING_ERROR][r]).reshape(-1)[0])}
        if thrown and policy.config.compensation:
            geometry = {"distance": float(np.asarray(c["complementary_info.release_distance"][r]).reshape(-1)[0]),
                        "height": float(np.asarray(c["complementary_info.release_height"][r]).reshape(-1)[0]),
                        "elevation": float(np.asarray(c["complementary_info.release_angle"][r]).reshape(-1)[0])}
            with torch.no_grad():
                v_r = method_reference(policy, a["color"], a["depth"], a["target"], a["mass"],
                                       a["mask"], action[:2], geometry)
            speed = float(np.asarray(c["complementary_info.executed_speed"][r]).reshape(-1)[0])
            a["compensation_index"] = compensation_index(policy.config, speed, v_r)
        buffers.add_attempt(a, policy.config)
    logger.info("offline replay: %d attempts, %d grasp and %d throw transitions (%.1f MB)",
                n, len(buffers.grasp), len(buffers.throw), buffers.store.nbytes / 1e6)
    return buffers


def frame_to_attempt(frame: dict, policy_cfg) -> dict:
    """The online recorder's frame (cgtl_lr.recorders.frames) as an attempt for the buffers."""
    thrown = bool(frame[S.THROWN][0])
    a = {"color": frame[S.COLOR], "depth": frame[S.DEPTH][..., 0], "target": frame[S.TARGET],
         "mass": float(frame[S.MASS][0]), "mask": frame[S.GRASP_MASK][..., 0],
         "action": frame[S.ACTION], "valid": bool(frame[S.VALID][0]),
         "grasp_success": bool(frame[S.GRASP_SUCCESS][0]), "thrown": thrown,
         "done": bool(frame[S.DONE][0]), "landing_error": float(frame[S.LANDING_ERROR][0])}
    if thrown and policy_cfg.compensation:
        # The action the policy chose: v_c of its bin (the arm may have run it slower).
        values = np.asarray(policy_cfg.compensation_values())
        chosen = float(frame[S.ACTION][3]) if policy_cfg.reference == "none" else float(frame[S.COMPENSATION_SPEED][0])
        a["compensation_index"] = int(np.argmin(np.abs(values - chosen)))
    return a


# ----------------------------------------------------------------------------- batches
class MixedBatches:
    """Iterator of {"grasp": batch, "throw": batch}, offline only or mixed with online data
    through lerobot's OnlineOfflineMixer."""

    def __init__(self, offline: AgentBuffers, online: AgentBuffers | None, cfg: CGTLTrainConfig,
                 learn_grasp_online: bool):
        from lerobot.rl.data_sources.data_mixer import OnlineOfflineMixer

        self.offline, self.online, self.cfg = offline, online, cfg
        self.learn_grasp_online = learn_grasp_online
        self.OnlineOfflineMixer = OnlineOfflineMixer

    def _sample(self, offline_buf, online_buf, use_online: bool):
        b = self.cfg.algorithm.batch_size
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
        return {"grasp": self._sample(self.offline.grasp, on.grasp if on else None, self.learn_grasp_online),
                "throw": self._sample(self.offline.throw, on.throw if on else None, True)}


def _device_sample(buffer):
    """Route a TransitionBuffer's sample to its device (OnlineOfflineMixer passes none)."""
    original = buffer.sample
    buffer.sample = lambda batch_size, device=None: original(batch_size, device or buffer.device)


# ----------------------------------------------------------------------------- checkpoints
def _rng_state(policy, buffers: list[AgentBuffers]) -> dict:
    return {"torch": torch.get_rng_state(), "policy": policy.rng.bit_generator.state,
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
            "buffers": [(b.grasp.get_state(), b.throw.get_state()) for b in buffers]}


def _set_rng_state(state: dict, policy, buffers: list[AgentBuffers]) -> None:
    torch.set_rng_state(state["torch"])
    if state.get("cuda") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    policy.rng.bit_generator.state = state["policy"]
    for b, (g, t) in zip(buffers, state["buffers"]):
        b.grasp.set_state(g)
        b.throw.set_state(t)


def save_checkpoint(out: Path, policy, algo: DoubleDQN, progress: dict, buffers: list[AgentBuffers],
                    online: AgentBuffers | None) -> Path:
    ckpt = out / "checkpoints" / "last"
    tmp = out / "checkpoints" / ".last.tmp"
    if tmp.exists():
        shutil.rmtree(tmp)
    policy.save_pretrained(tmp)
    state = {"algorithm": algo.training_state(), "progress": progress, "rng": _rng_state(policy, buffers)}
    if online is not None:
        s, g, t = online.store, online.grasp, online.throw
        state["online"] = {
            "store": {k: getattr(s, k)[:s.size].copy() for k in ("color", "depth", "target", "mass", "mask")},
            "grasp": {k: getattr(g, k)[:g.size].copy() for k in ("state", "next_state", "action", "reward", "done")},
            "throw": {k: getattr(t, k)[:t.size].copy() for k in ("state", "next_state", "action", "reward", "done")},
            "last_grasp_row": online._last_grasp_row}
    torch.save(state, tmp / "training_state.pt")
    if ckpt.exists():
        shutil.rmtree(ckpt)
    tmp.rename(ckpt)  # a checkpoint is whole or absent
    return ckpt


def _restore_online(online: AgentBuffers, saved: dict) -> None:
    s = online.store
    for k, v in saved["store"].items():
        getattr(s, k)[:len(v)] = v
    s.size = len(saved["store"]["mass"])
    for name in ("grasp", "throw"):
        buf = getattr(online, name)
        for k, v in saved[name].items():
            getattr(buf, k)[:len(v)] = v
        buf.size = len(saved[name]["reward"])
    online._last_grasp_row = saved["last_grasp_row"]


# ----------------------------------------------------------------------------- the pipeline
def prepare_are_net(cfg: CGTLTrainConfig, policy, out: Path) -> None:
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
                                            device=policy.config.device))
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


class TrainLogger:
    def __init__(self, out: Path, resume: bool):
        from torch.utils.tensorboard import SummaryWriter

        self.csv_path = out / "train_log.csv"
        self.fields = ["phase", "step", "attempts", "grasp_loss", "throw_loss", "grasp_q",
                       "grasp_success", "throw_success", "epsilon", "lr"]
        if not (resume and self.csv_path.exists()):
            with open(self.csv_path, "w", newline="") as f:
                csv.writer(f).writerow(self.fields)
        self.tb = SummaryWriter(str(out / "tensorboard"))

    def log(self, row: dict) -> None:
        with open(self.csv_path, "a", newline="") as f:
            csv.writer(f).writerow([row.get(k, "") for k in self.fields])
        for k, v in row.items():
            if isinstance(v, (int, float)) and k not in ("step",):
                self.tb.add_scalar(f"{row['phase']}/{k}", v, row["step"])

    def close(self) -> None:
        self.tb.close()


def train_cgtl(cfg: CGTLTrainConfig, policy_cfg) -> dict:
    from tqdm.auto import tqdm

    from cgtl_lr.policies.cgtl import POLICY_CLASSES
    from cgtl_lr.recorders.config import DatasetRecordConfig, EpisodeConfig, RecordConfig
    from cgtl_lr.recorders.journal import Journal
    from cgtl_lr.recorders.recorder import ShardRecorder, episode_seed, quiet_video_encoders
    from cgtl_lr.sim.env import GraspThrowEnv

    out = cfg.resolved_output_dir(policy_cfg.type)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_dir = out / "checkpoints" / "last"
    resuming = cfg.resume and (ckpt_dir / "training_state.pt").exists()
    torch.manual_seed(cfg.seed)
    device = torch.device(policy_cfg.device or "cpu")
    cls = POLICY_CLASSES[policy_cfg.type]
    if resuming:
        policy = cls.from_pretrained(str(ckpt_dir))
        policy.config.device = policy_cfg.device
    else:
        policy = cls(policy_cfg)
        prepare_are_net(cfg, policy, out)
    policy.to(device)
    policy.reset(cfg.seed)
    algo = DoubleDQN(policy, cfg.algorithm)
    (out / "train_config.json").write_text(json.dumps(_jsonable(cfg), indent=1))

    root = cfg.dataset.resolved_root()
    print(f"offline data: {root}")
    offline = offline_buffers(root, policy, cfg, device)
    online = AgentBuffers(cfg.max_replay_attempts, offline.store.color.shape[1], cfg.seed + 10, device)
    for b in (offline.grasp, offline.throw, online.grasp, online.throw):
        _device_sample(b)
    progress = {"offline_steps": 0, "online_sessions": 0, "online_attempts": 0,
                "grasps": 0, "throw_hits": 0, "throws": 0}
    if resuming:
        state = torch.load(ckpt_dir / "training_state.pt", weights_only=False)
        algo.load_training_state(state["algorithm"])
        progress = state["progress"]
        if "online" in state:
            _restore_online(online, state["online"])
        _set_rng_state(state["rng"], policy, [offline, online])
        print(f"resuming from {ckpt_dir}: {progress['offline_steps']} offline updates, "
              f"{progress['online_sessions']} online sessions")
    logger_ = TrainLogger(out, resuming)
    start = time.perf_counter()

    # ---- offline phase: Double DQN on the recorded attempts -----------------------------
    batches = MixedBatches(offline, None, cfg, learn_grasp_online=True)
    bar = tqdm(total=cfg.offline_steps, initial=progress["offline_steps"], desc=f"{policy.name} offline",
               disable=not cfg.progress, dynamic_ncols=True)
    policy.train()
    while progress["offline_steps"] < cfg.offline_steps:
        stats = algo.update(batches)
        progress["offline_steps"] += 1
        bar.update(1)
        step = progress["offline_steps"]
        if step % cfg.log_every == 0 or step == cfg.offline_steps:
            logs = stats.to_log_dict()
            bar.set_postfix(grasp_loss=f"{logs.get('grasp_loss', 0):.3f}", throw_loss=f"{logs.get('throw_loss', 0):.3f}")
            logger_.log({"phase": "offline", "step": step, "attempts": 0,
                         "lr": algo.optimizers["grasp"].param_groups[0]["lr"], **logs})
        if step % cfg.checkpoint_every == 0 or step == cfg.offline_steps:
            save_checkpoint(out, policy, algo, progress, [offline, online], online)
    bar.close()

    # ---- online phase: act in the simulator, record, learn ------------------------------
    online_root = Path(cfg.online.dataset_root) if cfg.online.dataset_root else out / "online_dataset"
    record_cfg = RecordConfig(
        dataset=DatasetRecordConfig(repo_id=cfg.online.dataset_repo_id, root=str(online_root),
                                    checkpoint_every=1_000_000),
        episode=EpisodeConfig(max_attempts=cfg.online.max_attempts_per_session),
        scene=cfg.online.scene, seed=cfg.seed + 1, progress=False)
    recorder = ShardRecorder(record_cfg, online_root, cfg.online.dataset_repo_id)
    journal = Journal(online_root)
    if cfg.online.attempts > progress["online_attempts"]:
        quiet_video_encoders()
        # Online episodes the training state does not know (a crash after recording one but
        # before its checkpoint) are dropped: data and learning stay in step.
        if journal.exists():
            for f in sorted(journal.path.glob("episode-*.npz")):
                if int(f.stem.split("-")[1]) >= progress["online_sessions"]:
                    f.unlink()
        online_root.parent.mkdir(parents=True, exist_ok=True)
        dataset = recorder._open(journal)
        env = GraspThrowEnv(cfg.online.scene, max_attempts=cfg.online.max_attempts_per_session)
        pool_names = [o.name for o in env.sim.object_pool]
        recorder.write_objects_table(env.sim.object_pool)
        mixed = MixedBatches(offline, online, cfg, learn_grasp_online=policy_cfg.grasp_learning_online)
        bar = tqdm(total=cfg.online.attempts, initial=progress["online_attempts"], desc=f"{policy.name} online",
                   disable=not cfg.progress, dynamic_ncols=True)

        def after_attempt(frame: dict) -> None:
            online.add_attempt(frame_to_attempt(frame, policy.config), policy.config,
                               learn_grasp=policy_cfg.grasp_learning_online)
            progress["online_attempts"] += 1
            progress["grasps"] += bool(frame[S.GRASP_SUCCESS][0])
            progress["throws"] += bool(frame[S.THROWN][0])
            progress["throw_hits"] += bool(frame[S.THROW_SUCCESS][0])
            policy.train()
            stats = None
            for _ in range(cfg.online.updates_per_attempt):
                stats = algo.update(mixed)
            policy.eval()
            policy._cache = None  # the networks changed: the next decision recomputes
            policy.epsilon = cfg.algorithm.epsilon(progress["online_attempts"])
            n = progress["online_attempts"]
            gsr = progress["grasps"] / n
            tsr = progress["throw_hits"] / max(1, progress["throws"])
            bar.update(1)
            bar.set_postfix(grasp=f"{100 * gsr:.0f}%", throw=f"{100 * tsr:.0f}%", eps=f"{policy.epsilon:.2f}")
            logger_.log({"phase": "online", "step": algo.updates, "attempts": n, "grasp_success": gsr,
                         "throw_success": tsr, "epsilon": policy.epsilon,
                         "lr": algo.optimizers["grasp"].param_groups[0]["lr"],
                         **(stats.to_log_dict() if stats else {})})

        try:
            while progress["online_attempts"] < cfg.online.attempts:
                session = progress["online_sessions"]
                seed = episode_seed(cfg.seed + 1, session)
                policy.epsilon = cfg.algorithm.epsilon(progress["online_attempts"])
                policy.eval()
                frames = recorder._episode(env, policy, seed, pool_names, on_attempt=after_attempt)
                journal.write_episode(session, frames)
                recorder._write_episode(dataset, frames)
                progress["online_sessions"] += 1
                save_checkpoint(out, policy, algo, progress, [offline, online], online)
        finally:
            bar.close()
            env.close()
            dataset.finalize()
            journal.remove()
    logger_.close()
    result = {"policy": policy.name, "offline_steps": progress["offline_steps"],
              "online_attempts": progress["online_attempts"], "online_sessions": progress["online_sessions"],
              "online_grasp_success": progress["grasps"] / max(1, progress["online_attempts"]),
              "online_throw_success": progress["throw_hits"] / max(1, progress["throws"]),
              "seconds": time.perf_counter() - start, "checkpoint": str(ckpt_dir)}
    (out / "metrics.json").write_text(json.dumps(result, indent=1))
    return result


def _jsonable(obj):
    import dataclasses

    if dataclasses.is_dataclass(obj):
        return {f.name: _jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return str(obj)
