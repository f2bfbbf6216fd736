"""Where a trained G-Net would grasp: Q_g on a few bins, and how object-aware its argmax is.

Run:  .venv/bin/python benchmarks/bench_grasp.py --policy outputs/train/g_ipe/checkpoints/last
          [--objects seen] [--states 80] [--figure docs/figures/grasp_q_maps.png] [--json PATH]

On `--states` seeded bins (8 objects each, fresh drops and the bins left after a few heuristic
grasps) it prints, for the policy's Q_g:
  * unmasked: how often the argmax over every pixel and rotation lies on an object (the
    segmentation), against the share of pixels that are objects (a random pixel's chance);
  * the decision: how often the policy's own choice lies on an object, and its median
    distance from that object's centre of mass;
and draws the best Q over rotations for four bins beside their heightmaps.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import cgtl_lr  # noqa: E402,F401
from cgtl_lr.policies.factory import load_trained_policy  # noqa: E402
from cgtl_lr.policies.scripted import HeuristicPolicy  # noqa: E402
from cgtl_lr.rollout import run_attempt  # noqa: E402
from cgtl_lr.sim.config import SceneConfig  # noqa: E402
from cgtl_lr.sim.env import GraspThrowEnv  # noqa: E402
from cgtl_lr.utils.threads import configure_torch_threads  # noqa: E402


def states(objects: str, n: int):
    """(observation, segmentation, object centres in pixels) of n seeded bins."""
    env = GraspThrowEnv(SceneConfig(num_objects=8, objects=objects), max_attempts=30)
    heuristic = HeuristicPolicy(seed=0)
    out, seed = [], 0
    while len(out) < n:
        obs, _ = env.reset(seed=10_000 + seed)
        for k in range(4):  # the fresh bin, then after 1, 2, 3 heuristic attempts
            sim = env.unwrapped.sim
            seg = sim.observe(with_segmentation=True).segmentation.copy()
            geo = sim.renderer.heightmap_geometry
            centres = [geo.world_to_pixel(p[:2]) for p in sim.object_positions()]
            out.append((obs, seg, centres))
            _, obs, terminated, truncated = run_attempt(env, heuristic, obs)
            if terminated or truncated or len(out) >= n:
                break
        seed += 1
    env.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", required=True, help="a trained CGTL-family checkpoint")
    ap.add_argument("--objects", default="seen")
    ap.add_argument("--states", type=int, default=80)
    ap.add_argument("--figure", type=Path, default=Path("outputs/bench_grasp/grasp_q_maps.png"))
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    configure_torch_threads()
    policy = load_trained_policy(args.policy)
    shots = states(args.objects, args.states)
    unmasked_on, object_share, chosen_on, distances = [], [], [], []
    for obs, seg, centres in shots:
        policy.reset(0)
        q = policy.grasp_map(obs)
        flat = int(torch.argmax(q))
        _, rest = divmod(flat, q.shape[1] * q.shape[2])
        v, u = divmod(rest, q.shape[2])
        unmasked_on.append(bool(seg[v, u] >= 0))
        object_share.append(float((seg >= 0).mean()))
        choice = policy.choose_grasp(obs)
        cu, cv = choice.pixel
        obj = int(seg[cv, cu])
        chosen_on.append(obj >= 0)
        if obj >= 0:
            distances.append(float(np.linalg.norm(np.asarray(centres[obj]) - (cu, cv))) * 280 / seg.shape[0])
    result = {"policy": args.policy, "objects": args.objects, "states": len(shots),
              "unmasked_argmax_on_object": float(np.mean(unmasked_on)),
              "random_pixel_on_object": float(np.mean(object_share)),
              "decision_on_object": float(np.mean(chosen_on)),
              "decision_distance_from_com_mm_median": float(np.median(distances)) if distances else float("nan")}
    print(f"{args.policy} on {len(shots)} {args.objects} bins:")
    print(f"  unmasked argmax of Q_g on an object: {100 * result['unmasked_argmax_on_object']:.0f} % "
          f"(a random pixel: {100 * result['random_pixel_on_object']:.0f} %)")
    print(f"  the policy's grasp on an object: {100 * result['decision_on_object']:.0f} %, a median "
          f"{result['decision_distance_from_com_mm_median']:.0f} mm from its centre of mass")
    figure(policy, shots[::max(1, len(shots) // 4)][:4], args.figure)
    print(f"  figure: {args.figure}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))
    return 0


def figure(policy, shots, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(shots), figsize=(3.2 * len(shots), 6.4))
    for k, (obs, _, _) in enumerate(shots):
        policy.reset(0)
        q = policy.grasp_map(obs)
        choice = policy.choose_grasp(obs)
        u, v = choice.pixel
        a = choice.rotation * np.pi / policy.config.rotations
        for row, image in enumerate((obs["depth"][..., 0], q.amax(dim=0).numpy())):
            ax = axes[row, k]
            ax.imshow(image, cmap="viridis" if row else "gray")
            ax.plot([u - 34 * np.cos(a), u + 34 * np.cos(a)], [v + 34 * np.sin(a), v - 34 * np.sin(a)], "r-", lw=2)
            ax.axis("off")
        axes[0, k].set_title(f"bin {k + 1}: heightmap, chosen grasp", fontsize=8)
        axes[1, k].set_title("Q_g, best over rotations", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
