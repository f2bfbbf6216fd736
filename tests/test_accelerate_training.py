"""Data-parallel training with Accelerate: two CPU processes (torchrun, which `accelerate launch
--multi_gpu` runs too; gloo on 127.0.0.1), a tiny budget; both hold the same weights after every update although each learned from its own
batches (the gradients are averaged), and the run writes one checkpoint and one online dataset."""

from __future__ import annotations

import json
import socket

import torch

from cli import REPO_ROOT, run_cli


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_hold_the_same_weights_after_each_update(tiny_dataset, tmp_path, monkeypatch):
    from cgtl_lr.datasets.validate import validate_dataset

    monkeypatch.setenv("GLOO_SOCKET_IFNAME", "lo")  # the processes talk over the loopback alone

    spy, out = tmp_path / "spy", tmp_path / "run"
    proc = run_cli(
        "torchrun", "--nproc_per_node=2", "--nnodes=1", "--master_addr=127.0.0.1",
        f"--master_port={free_port()}", str(REPO_ROOT / "tests" / "support" / "ddp_spy.py"), str(spy),
        "--policy.type=cgtl", "--policy.encoder_resolution=64", "--policy.are_encoder_resolution=64",
        "--policy.fusion_channels=32", "--policy.device=cpu",
        "--dataset.repo_id=local/tiny", f"--dataset.root={tiny_dataset[0]}", f"--output_dir={out}",
        "--are_net.steps=2", "--are_net.batch_size=2",  # ARE-Net first, data-parallel too
        "--offline_steps=2", "--algorithm.batch_size=2", "--algorithm.grasp_batch_size=4",
        "--online.attempts=2", "--online.max_attempts_per_session=2", "--online.scene.num_objects=3",
        "--checkpoint_every=1", "--seed=3", "--progress=false", timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]

    saved = {(p, n): torch.load(spy / f"process{p}-update{n}.pt") for p in (0, 1)
             for n in range(5) if (spy / f"process{p}-update{n}.pt").exists()}
    updates = sorted({n for _, n in saved})
    assert updates == [0, 1, 2, 3, 4]  # 2 offline updates, 2 online attempts of 1 update each
    assert {p for p, _ in saved} == {0, 1}
    for n in updates:
        a, b = saved[0, n]["weights"], saved[1, n]["weights"]
        for k in a:
            assert torch.equal(a[k], b[k]), (n, k)
    first, initial = saved[0, 1]["weights"], saved[0, 0]["weights"]
    assert any(not torch.equal(first[k], initial[k]) for k in first if first[k].is_floating_point())
    # Each process learned from its own batches: the losses each computed before the averaging
    # differ, so identical weights are the averaged gradients' doing.
    assert any(saved[0, n]["losses"] != saved[1, n]["losses"] for n in updates[1:])

    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["offline_steps"] == 2 and metrics["online_attempts"] == 2
    assert (out / "checkpoints" / "last" / "training_state.pt").exists()
    state = torch.load(out / "checkpoints" / "last" / "training_state.pt", weights_only=False)
    assert len(state["rng_by_process"]) == 2  # a resume continues each process's random stream
    online = out / "online_dataset"
    assert validate_dataset(online) == []  # process 0 alone recorded the online attempts, once
    assert json.loads((online / "meta" / "info.json").read_text())["total_frames"] == 2
