"""Decision time, training throughput and replay memory of the CGTL policy.

Run:  .venv/bin/python benchmarks/bench_policy.py [--policy cgtl] [--backbone fcn]
          [--grasp-width 16] [--are-resolution 224] [--device cpu] [--precision auto|fp32|bf16] [--repeats 30] [--updates 10]
          [--replay-attempts 10000] [--json PATH]

Prints labelled figures (and writes `decision_ms`, `train_samples_per_s` and the parts to
--json) and exits 1 if a target is missed:
  * one decision (G-Net, ARE-Net, MTC-Net and PE-AD, from a fresh observation to the throw
    speed) in under 50 ms (median), with the time of each part;
  * Double DQN training throughput of at least 200 samples/s (grasp and throw transitions
    together, at the algorithm's batch sizes);
  * a replay store of 10,000 attempts in under 4 GB (filled, so the pages are really used).
Inputs are random heightmaps: the cost of the networks does not depend on what they show.
Torch runs on the threads `cgtl_lr.utils.threads` gives one process (all cores), in the
policy's precision (`--precision`, default auto: bfloat16 where the CPU has AMX-BF16).
It first prints the host's speed (`host_gflops`: a float32 1024 x 1024 matmul on one thread
and on all): the same nominal 2-vCPU machine ran the same code's decision in 68 ms one
session and 155-230 ms the next (2026-12-22), so figures from different sessions compare
only beside it.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from cgtl_lr.learning.double_dqn import DoubleDQN, DoubleDQNConfig  # noqa: E402
from cgtl_lr.learning.replay import ARE_FEATURES, AgentBuffers, AttemptStore  # noqa: E402
from cgtl_lr.physics import release_speed_with_reason  # noqa: E402
from cgtl_lr.policies.cgtl import METHOD_CONFIGS, POLICY_CLASSES  # noqa: E402
from cgtl_lr.utils.precision import PRECISIONS, compute_dtype  # noqa: E402
from cgtl_lr.utils.threads import configure_torch_threads  # noqa: E402

TARGET_DECISION_MS = 50.0
TARGET_SAMPLES_PER_S = 200.0
TARGET_REPLAY_GB = 4.0
SIZE = 224
GEOMETRY = {"distance": 0.62, "height": -0.42, "elevation": np.pi / 4}
ARE_FEATURE_SHAPE = (1024, 4, 4)  # ResNet-18 ARE-Net at 112 px: two trunks of 512 channels


def random_observation(rng: np.random.Generator) -> dict:
    mask = np.zeros((SIZE, SIZE), bool)
    mask[100:116, 96:120] = True
    return {"color": rng.integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8),
            "depth": (rng.random((SIZE, SIZE, 1)) * 0.06).astype(np.float32),
            "target": np.array([0.06, 0.64, -0.30]), "mass": np.array([0.05]), "grasp_mask": mask}


def timed(fn, repeats: int) -> float:
    """Median seconds of fn() over `repeats` calls, after two warm-up calls."""
    fn()
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        if torch.cuda.is_available():
            torch.cuda.synchronize()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def host_gflops(seconds: float = 0.5) -> dict:
    """The host's float32 matmul speed [GFLOPS] on one torch thread and on all of them."""
    threads, out = torch.get_num_threads(), {}
    a, b = torch.randn(1024, 1024), torch.randn(1024, 1024)
    for name, n in (("one_thread", 1), ("all_threads", threads)):
        torch.set_num_threads(n)
        a @ b
        count, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            a @ b
            count += 1
        out[name] = 2 * 1024 ** 3 * count / (time.perf_counter() - start) / 1e9
    torch.set_num_threads(threads)
    return out


def bench_decision(policy, repeats: int, rng) -> dict:
    observations = [random_observation(rng) for _ in range(4)]
    i = [0]

    def decide():
        obs = observations[i[0] % len(observations)]
        i[0] += 1
        policy.reset(0)  # a new observation: every network runs, no failure memory
        obs = dict(obs, color=obs["color"].copy())
        grasp = policy.choose_grasp(obs)
        return policy.choose_throw(obs, grasp, GEOMETRY)

    total = timed(decide, repeats)
    parts = {}
    device = next(policy.parameters()).device
    obs = observations[0]
    color = torch.from_numpy(obs["color"]).permute(2, 0, 1)[None].float().to(device) / 255
    depth = torch.from_numpy(obs["depth"][..., 0])[None, None].to(device)
    target = torch.tensor(np.asarray(obs["target"][:2], np.float32)[None], device=device)
    mass = torch.tensor([0.05], device=device)
    pixel = torch.tensor([[100, 100]], device=device)
    with torch.inference_mode(), policy.autocast():
        parts["G-Net"] = timed(lambda: policy.gnet(color, depth, target), repeats)
        q_g, g_u, g_p = policy.gnet(color, depth, target)
        if policy.are_net is not None:
            mask = torch.from_numpy(obs["grasp_mask"])[None, None].to(device)
            are = policy.are_net  # as a decision computes it: the features, then k at the object's pixels
            parts["ARE-Net"] = timed(lambda: are.object_k_from_features(are.image_features(color, depth), mass,
                                                                         color.shape[-2:], mask.float()), repeats)
            k_u = policy.are_net.image_features(color, depth)
        else:
            k_u = None
        if policy.mtc is not None:
            parts["MTC-Net"] = timed(lambda: policy.mtc(color=color, depth=depth, target_xy=target, mass=mass,
                                                        g_u=g_u, g_p=g_p, q_g=q_g, k_u=k_u, at=pixel,
                                                        object_k=torch.tensor([0.02], device=device)), repeats)
    parts["PE-AD"] = timed(lambda: release_speed_with_reason(GEOMETRY["distance"], GEOMETRY["height"], 0.05, 0.04,
                                                             GEOMETRY["elevation"]), repeats)
    return {"total": total, **parts}


def bench_training(policy, updates: int, rng) -> dict:
    device = next(policy.parameters()).device
    buffers = AgentBuffers(64, SIZE, 0, device)
    store, grasp, throw = buffers.store, buffers.grasp, buffers.throw
    for i in range(64):
        obs = random_observation(rng)
        store.add(obs["color"], obs["depth"], obs["target"], 0.05, obs["grasp_mask"])
        grasp.add(i, (100, 100, int(rng.integers(18))), float(rng.random() < 0.5), i + 1 if i < 63 else -1, False)
        throw.add(i, (100, 100, int(rng.integers(policy.config.compensation_bins))), float(rng.random()), -1, True)
    algo = DoubleDQN(policy, DoubleDQNConfig())
    cfg = algo.config
    for agent, buffer in (("grasp", grasp), ("throw", throw)):  # as cgtl-train samples them
        buffer.next_states, buffer.state_keys = algo.bootstraps(agent), algo.state_keys(agent)
    if ARE_FEATURES in algo.state_keys("throw"):  # stored once an attempt, as cgtl-train does
        buffers.fill_features(algo.are_features)

    def batches():
        while True:
            yield {"grasp": grasp.sample(cfg.grasp_batch_size, device),
                   "throw": throw.sample(cfg.batch_size, device) if policy.mtc is not None else None}

    it = batches()
    policy.train()
    algo.update(it)
    start = time.perf_counter()
    for _ in range(updates):
        algo.update(it)
    if torch.cuda.is_available():
        torch.cuda.synchronize()
    seconds = (time.perf_counter() - start) / updates
    samples = cfg.grasp_batch_size + (cfg.batch_size if policy.mtc is not None else 0)
    policy.eval()
    return {"update_s": seconds, "samples_per_s": samples / seconds, "grasp_batch": cfg.grasp_batch_size,
            "throw_batch": cfg.batch_size if policy.mtc is not None else 0}


def bench_replay(attempts: int, rng) -> dict:
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # GB (ru_maxrss in kB)
    store = AttemptStore(attempts, SIZE)
    obs = random_observation(rng)
    store.features = np.zeros((attempts, *ARE_FEATURE_SHAPE), np.int16)  # ARE-Net's k_u, as CGTL stores them
    start = time.perf_counter()
    for i in range(attempts):
        store.add(obs["color"], obs["depth"], obs["target"], 0.05, obs["grasp_mask"])
        store.features[i] = 1
    fill = time.perf_counter() - start
    rss_after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    return {"bytes": store.nbytes, "per_attempt": store.nbytes / attempts, "rss_growth_gb": rss_after - rss_before,
            "fill_s": fill}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    defaults = METHOD_CONFIGS["cgtl"]()
    ap.add_argument("--policy", default="cgtl", choices=sorted(METHOD_CONFIGS))
    ap.add_argument("--backbone", default=defaults.backbone, help="G-Net: fcn, or a ResNet")
    ap.add_argument("--resolution", type=int, default=defaults.encoder_resolution,
                    help="encoder_resolution of a ResNet G-Net")
    ap.add_argument("--grasp-width", type=int, default=defaults.grasp_width,
                    help="grasp_width of the fcn G-Net (channels of its quarter-resolution layers)")
    ap.add_argument("--are-resolution", type=int, default=defaults.are_encoder_resolution)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--precision", default=defaults.precision, choices=PRECISIONS,
                    help="the networks' arithmetic (auto: bfloat16 where the device has it natively)")
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--updates", type=int, default=10)
    ap.add_argument("--replay-attempts", type=int, default=10_000)
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()
    configure_torch_threads()
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    cfg = METHOD_CONFIGS[args.policy](backbone=args.backbone, encoder_resolution=args.resolution,
                                      grasp_width=args.grasp_width,
                                      are_encoder_resolution=args.are_resolution, device=args.device,
                                      precision=args.precision)
    policy = POLICY_CLASSES[args.policy](cfg).to(args.device).eval()
    width = f" (width {args.grasp_width})" if args.backbone == "fcn" else ""
    print(f"{args.policy}: G-Net {args.backbone}{width}, ARE-Net {cfg.are_backbone} at {args.are_resolution} px, "
          f"on {args.device} ({torch.get_num_threads()} CPU threads), computing in "
          f"{str(compute_dtype(args.precision, args.device)).removeprefix('torch.')} (precision {args.precision})")

    host = host_gflops()
    print(f"host: {host['one_thread']:.1f} GFLOPS on one thread, {host['all_threads']:.1f} on "
          f"{torch.get_num_threads()} (float32 matmul)")
    d = bench_decision(policy, args.repeats, rng)
    print(f"decision (median of {args.repeats}): {1000 * d['total']:.1f} ms "
          f"(target < {TARGET_DECISION_MS:.0f} ms)")
    for name in ("G-Net", "ARE-Net", "MTC-Net", "PE-AD"):
        if name in d:
            print(f"  {name:8s} {1000 * d[name]:7.2f} ms")

    t = bench_training(policy, args.updates, rng)
    print(f"Double DQN training: {t['update_s']:.2f} s per update of {t['grasp_batch']} grasp + "
          f"{t['throw_batch']} throw transitions -> {t['samples_per_s']:.1f} samples/s "
          f"(target >= {TARGET_SAMPLES_PER_S:.0f})")

    r = bench_replay(args.replay_attempts, rng)
    gb = r["bytes"] / 1e9
    print(f"replay store: {args.replay_attempts} attempts in {gb:.2f} GB ({r['per_attempt'] / 1e3:.0f} kB each; "
          f"peak RSS grew {r['rss_growth_gb']:.2f} GB; filled in {r['fill_s']:.1f} s) "
          f"(target < {TARGET_REPLAY_GB:.0f} GB for 10,000)")

    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({
            "policy": args.policy, "backbone": args.backbone, "grasp_width": args.grasp_width, "threads": torch.get_num_threads(),
            "precision": args.precision, "dtype": str(compute_dtype(args.precision, args.device)),
            "decision_ms": 1000 * d["total"], "parts_ms": {k: 1000 * v for k, v in d.items() if k != "total"},
            "train_samples_per_s": t["samples_per_s"], "update_s": t["update_s"],
            "replay_gb_per_10000": gb * 10_000 / args.replay_attempts, "host_gflops": host}, indent=1))
    ok = True
    if 1000 * d["total"] >= TARGET_DECISION_MS:
        print(f"MISSED: decision {1000 * d['total']:.1f} ms >= {TARGET_DECISION_MS:.0f} ms")
        ok = False
    if t["samples_per_s"] < TARGET_SAMPLES_PER_S:
        print(f"MISSED: training {t['samples_per_s']:.1f} samples/s < {TARGET_SAMPLES_PER_S:.0f}")
        ok = False
    if gb * 10_000 / args.replay_attempts >= TARGET_REPLAY_GB:
        print(f"MISSED: replay {gb:.2f} GB for {args.replay_attempts} attempts")
        ok = False
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
