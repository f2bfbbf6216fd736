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


def train_two_processes(dataset_root, spy, out, *extra: str):
    """cgtl-train on a tiny budget in two torchrun processes, each saving its weights to `spy`."""
    proc = run_cli(
        "torchrun", "--nproc_per_node=2", "--nnodes=1", "--master_addr=127.0.0.1",
        f"--master_port={free_port()}", str(REPO_ROOT / "tests" / "support" / "ddp_spy.py"), str(spy),
        "--policy.type=cgtl", "--policy.encoder_resolution=64", "--policy.are_encoder_resolution=64",
        "--policy.fusion_channels=32", "--policy.device=cpu",
        "--dataset.repo_id=local/tiny", f"--dataset.root={dataset_root}", f"--output_dir={out}",
        "--are_net.steps=2", "--are_net.batch_size=2",  # ARE-Net first, data-parallel too
        "--offline_steps=2", "--algorithm.batch_size=2", "--algorithm.grasp_batch_size=4",
        "--online.attempts=2", "--online.max_attempts_per_session=2", "--online.scene.num_objects=3",
        "--checkpoint_every=1", "--seed=3", "--progress=false", *extra, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]


def test_two_processes_hold_the_same_weights_after_each_update(tiny_dataset, tmp_path, monkeypatch):
    from cgtl_lr.datasets.validate import validate_dataset

    monkeypatch.setenv("GLOO_SOCKET_IFNAME", "lo")  # the processes talk over the loopback alone

    spy, out = tmp_path / "spy", tmp_path / "run"
    train_two_processes(tiny_dataset[0], spy, out)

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


def test_two_processes_resume_to_the_run_they_would_have_made(tiny_dataset, tmp_path, monkeypatch):
    """Stopped after 2 online attempts and resumed to 4, the two processes end with the weights
    of a run that made the 4 at once, and the same metrics."""
    monkeypatch.setenv("GLOO_SOCKET_IFNAME", "lo")
    stopped, whole = tmp_path / "stopped", tmp_path / "whole"
    train_two_processes(tiny_dataset[0], tmp_path / "spy_a", stopped)
    train_two_processes(tiny_dataset[0], tmp_path / "spy_b", stopped, "--online.attempts=4", "--resume=true")
    train_two_processes(tiny_dataset[0], tmp_path / "spy_c", whole, "--online.attempts=4")
    last = max(int(p.stem.rsplit("update", 1)[1]) for p in (tmp_path / "spy_c").glob("process0-update*.pt"))
    assert (tmp_path / "spy_b" / f"process0-update{last}.pt").exists()  # the resumed run got as far
    assert not (tmp_path / "spy_b" / "process0-update1.pt").exists()  # and did not start again
    for process in (0, 1):
        resumed = torch.load(tmp_path / "spy_b" / f"process{process}-update{last}.pt")["weights"]
        straight = torch.load(tmp_path / "spy_c" / f"process{process}-update{last}.pt")["weights"]
        for k in straight:
            assert torch.equal(resumed[k], straight[k]), (process, k)
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (stopped, whole))
    assert a["online_attempts"] == b["online_attempts"] == 4
    same = [k for k in b if "seconds" not in k and k != "checkpoint"]  # (their own paths and times)
    assert {k: a[k] for k in same} == {k: b[k] for k in same}
