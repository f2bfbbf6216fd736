"""What a training run can start from besides its own data: another run's G-Net
(`CGTLTrainConfig.grasp_from`) and ARE-Net's features of the offline states computed by an
earlier run (`CGTLTrainConfig.are_features_cache`); cgtl-bench-paper shares both between methods."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from cgtl_lr.learning.checkpoints import load_training_state
from cgtl_lr.learning.replay import ARE_FEATURES, AgentBuffers
from cgtl_lr.utils.jsonable import jsonable

GNET_CONFIG_FIELDS = ("backbone", "grasp_resolution", "grasp_width", "grasp_use_color", "bin_wall_height",
                      "encoder_resolution", "image_size", "rotations", "fusion_channels")


def grasp_reward_settings(reward: dict | None, defaults: dict) -> dict:
    """The reward settings a G-Net learned r_g with: a field its checkpoint predates has its
    default, and where a counterfactual throw is judged (`counterfactual_height`) enters r_g only
    with `hindsight_throw` (otherwise it shapes the throw agent's targets alone)."""
    settings = {**defaults, **(reward or {})}
    if not settings.get("hindsight_throw"):
        settings.pop("counterfactual_height", None)
    return settings


def load_grasp_agent(path: str, policy, algo) -> None:
    """G-Net's weights, its target network and its optimizer's state from the checkpoint of
    another run (`CGTLTrainConfig.grasp_from`); its G-Net and grasp reward must be this policy's."""
    from safetensors.torch import load_file

    ckpt = Path(path)
    if not (ckpt / "model.safetensors").is_file() or not (ckpt / "training_state.pt").is_file():
        raise FileNotFoundError(f"grasp_from: expected a training checkpoint (model.safetensors and "
                                f"training_state.pt) in {ckpt}")
    theirs = json.loads((ckpt / "config.json").read_text())
    ours = jsonable(policy.config)
    differ = [k for k in GNET_CONFIG_FIELDS if theirs.get(k) != ours.get(k)]
    defaults = jsonable(type(policy.config.reward)())
    if grasp_reward_settings(theirs.get("reward"), defaults) != grasp_reward_settings(ours.get("reward"), defaults):
        differ.append("reward")
    if differ:
        raise ValueError(f"grasp_from: {ckpt}'s G-Net differs from this policy's in {differ}")
    weights = load_file(str(ckpt / "model.safetensors"))
    policy.gnet.load_state_dict({k[len("gnet."):]: v for k, v in weights.items() if k.startswith("gnet.")})
    state = load_training_state(ckpt)["algorithm"]
    algo.target_gnet.load_state_dict({k[len("target_gnet."):]: v for k, v in state["targets"].items()
                                      if k.startswith("target_gnet.")})
    algo.optimizers["grasp"].load_state_dict(state["optimizers"]["grasp"])
    algo.schedulers["grasp"].load_state_dict(state["schedulers"]["grasp"])


def store_are_features(buffers: AgentBuffers, algo, start: int = 0, cache: str | None = None,
                       source: str = "") -> None:
    """ARE-Net's features of the stored states from row `start`, where throw updates read them
    (frozen: computed once a state, not once a sample). With `cache` (a .npz file) the features
    of all rows are read from it when it was written for the same ARE-Net weights, `source`
    (the data) and row count, else computed and written there."""
    if ARE_FEATURES not in algo.state_keys("throw"):
        return
    if cache is None or start != 0:
        buffers.fill_features(algo.are_features, start)
        return
    store, path = buffers.store, Path(cache)
    key = json.dumps({"are_net": _weights_digest(algo.policy.are_net), "source": source, "rows": store.size})
    if path.is_file():
        with np.load(path) as saved:
            if str(saved["key"]) == key:
                store.features = np.zeros((store.capacity, *saved["features"].shape[1:]), np.int16)
                store.features[:store.size] = saved["features"]
                return
    buffers.fill_features(algo.are_features, start)
    if store.features is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, key=np.array(key), features=store.features[:store.size])
        tmp.rename(path)  # whole or absent


def _weights_digest(module: torch.nn.Module) -> str:
    import hashlib

    digest = hashlib.sha256()
    for name, t in sorted(module.state_dict().items()):
        digest.update(name.encode())
        digest.update(t.detach().cpu().contiguous().view(-1).view(torch.uint8).numpy().tobytes())
    return digest.hexdigest()
