"""Faults in recorded datasets and stray files: each named, none a traceback, nothing in the cwd."""

from __future__ import annotations

import importlib.util
import os
import shutil

import pytest

from cgtl_lr.datasets.validate import validate_dataset
from cgtl_lr.recorders.journal import Journal

from cli import assert_one_line_error, run_cli

DATA_FILE = "data/chunk-000/file-000.parquet"
COLOR_VIDEO = "videos/observation.images.color/chunk-000/file-000.mp4"


@pytest.fixture
def copy_of(tiny_dataset, tmp_path):
    root = tmp_path / "tiny"
    shutil.copytree(tiny_dataset[0], root)
    return root


def truncate(path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def validate(root):
    return run_cli("cgtl-dataset", "validate", "--repo-id", "local/tiny", "--root", str(root))


# --- 5. unreadable data files, killed recordings -----------------------------------------------

def test_validate_names_a_truncated_data_file(copy_of):
    truncate(copy_of / DATA_FILE)
    out = validate(copy_of)
    assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr[-2000:]
    line = next(line for line in out.stdout.splitlines() if DATA_FILE in line)
    assert "expected a complete, readable parquet file" in line and "ArrowInvalid" in line
    assert "--resume=true" not in out.stdout  # nothing says this one was a killed recording


def test_validate_says_a_killed_recording_is_repaired_by_resume(copy_of):
    # What a SIGKILL mid-recording leaves: the journal beside the dataset (begun at the last
    # checkpoint) and the data file lerobot's writer had open, without its footer.
    journal = Journal(copy_of)
    journal.begin(base_episodes=2)
    (journal.path / "episode-000002.npz").write_bytes(b"")
    truncate(copy_of / DATA_FILE, keep=0.9)
    out = validate(copy_of)
    assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr[-2000:]
    assert DATA_FILE in out.stdout
    killed = next(line for line in out.stdout.splitlines() if "recording:" in line)
    assert "killed" in killed and "--resume=true" in killed and str(journal.path) in killed


# --- 6. a video cut short --------------------------------------------------------------------

def cut_video(path, keep: float = 1 / 3) -> None:
    """Keep the first `keep` of the video's packets, re-muxed into a valid, shorter mp4."""
    import av

    shorter = path.with_name("cut.mp4")
    with av.open(str(path)) as src, av.open(str(shorter), "w") as dst:
        stream = src.streams.video[0]
        out_stream = dst.add_stream_from_template(stream)
        packets = [p for p in src.demux(stream) if p.dts is not None]
        for packet in packets[: max(1, int(len(packets) * keep))]:
            packet.stream = out_stream
            dst.mux(packet)
    os.replace(shorter, path)


def test_validate_finds_a_colour_video_cut_to_a_third(copy_of):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.datasets.video_utils import FrameTimestampError

    cut_video(copy_of / COLOR_VIDEO)
    dataset = LeRobotDataset("local/tiny", root=copy_of, video_backend="pyav")
    dataset[0]  # the first frames still load, as the old first-frame check saw
    with pytest.raises(FrameTimestampError):
        dataset[len(dataset) - 1]
    problems = validate_dataset(copy_of)
    assert [p.feature for p in problems] == ["observation.images.color"]
    assert COLOR_VIDEO in problems[0].expected and "missing" in problems[0].found
    out = validate(copy_of)
    assert out.returncode == 1 and "observation.images.color" in out.stdout
    assert "Traceback" not in out.stderr


# --- 8. show: an index out of range, 10. its default output -------------------------------------

def test_show_names_the_valid_index_range(tiny_dataset, tmp_path):
    n = tiny_dataset[1].frames
    out = run_cli("cgtl-dataset", "show", "--repo-id", "local/tiny", "--root", str(tiny_dataset[0]),
                  "--index", "999", cwd=tmp_path)
    assert_one_line_error(out, "cgtl-dataset show", "--index", f"[0, {n - 1}]", "999")
    out = run_cli("cgtl-dataset", "show", "--repo-id", "local/tiny", "--root", str(tmp_path / "none"),
                  cwd=tmp_path)
    assert_one_line_error(out, "cgtl-dataset show", "--root", str(tmp_path / "none"))


def test_show_writes_under_outputs_not_into_the_current_directory(tiny_dataset, tmp_path):
    out = run_cli("cgtl-dataset", "show", "--repo-id", "local/tiny", "--root", str(tiny_dataset[0]),
                  "--index", "1", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    drawn = tmp_path / "outputs" / "datasets" / "local" / "tiny_views" / "attempt_1.png"
    assert drawn.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["outputs"]


def test_mujoco_warnings_go_to_stderr_not_to_a_log_file_in_the_cwd(tmp_path):
    import subprocess
    import sys

    from cli import REPO_ROOT

    diverge = ("import cgtl_lr, mujoco\n"
               "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/>"
               "<geom size=\"0.1\"/></body></worldbody></mujoco>')\n"
               "d = mujoco.MjData(m); d.qpos[0] = float('nan'); mujoco.mj_step(m, d)\n")
    out = subprocess.run([sys.executable, "-c", diverge], capture_output=True, text=True,
                         cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(REPO_ROOT)})
    assert out.returncode == 0, out.stderr
    assert "WARNING: Nan, Inf or huge value in QPOS" in out.stderr
    assert list(tmp_path.iterdir()) == []  # no MUJOCO_LOG.TXT


# --- 14. lerobot's dataset viewer on a recorded dataset ------------------------------------------

@pytest.mark.skipif(importlib.util.find_spec("rerun") is None,
                    reason="rerun-sdk is not installed (pip install -e '.[viz]')")
def test_lerobot_dataset_viz_saves_an_episode_of_a_recorded_dataset(tiny_dataset, tmp_path):
    out = run_cli("lerobot-dataset-viz", "--repo-id", "local/tiny", "--root", str(tiny_dataset[0]),
                  "--episode-index", "0", "--save", "1", "--output-dir", str(tmp_path / "viz"),
                  "--num-workers", "0", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    saved = (tmp_path / "viz" / "local_tiny_episode_0.rrd").read_bytes()
    assert saved[:4] == b"RRF2"  # a Rerun recording
    assert b"observation.images.color" in saved and b"observation.images.depth" in saved
