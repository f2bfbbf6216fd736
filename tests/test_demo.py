"""The main job (`make run` = cgtl-demo): records, films a recorded throw, and says what it did."""

import json

import numpy as np
import pandas as pd
import pytest

from cli import run_cli


@pytest.mark.slow
def test_main_job_films_a_recorded_throw_and_says_when_complete(tmp_path):
    root = tmp_path / "demo"
    args = [f"--dataset.root={root}", "--dataset.num_episodes=1", "--episode.max_attempts=4"]
    first = run_cli("cgtl-demo", *args, cwd=tmp_path, timeout=600)
    assert first.returncode == 0, first.stderr[-2000:]
    assert "objects drawn from the 'seen' set" in first.stdout
    views = tmp_path / "demo_views"
    for name in ("cell.png", "throw.mp4", "attempt.png"):
        assert (views / name).stat().st_size > 1000, name
    # The film is the recorded attempt: replayed from its seed, it lands where the frame says.
    data = pd.concat(pd.read_parquet(f) for f in sorted((root / "data").rglob("*.parquet")))
    thrown = data[data["complementary_info.thrown"].astype(bool)]
    if len(thrown):
        assert "filmed the first recorded throw" in first.stdout
        line = [ln for ln in first.stdout.splitlines() if ln.startswith("filmed")][0]
        recorded = [ln for ln in first.stdout.splitlines() if ln.strip().startswith(
            f"attempt {int(thrown['frame_index'].iloc[0]):2d}:")][0].strip()
        assert line.endswith(recorded), (line, recorded)
        # long enough for the flight and the landing (30 fps; a flight takes ~0.5 s, the object
        # is followed until it rests)
        import av

        with av.open(str(views / "throw.mp4")) as video:
            assert video.streams.video[0].frames >= 45
    # "landed out of the box camera's view" and "landed outside the box" are one message now
    assert "camera's view" not in first.stdout
    second = run_cli("cgtl-demo", *args, cwd=tmp_path, timeout=600)
    assert second.returncode == 0, second.stderr[-2000:]
    assert "already holds all 1 bin sessions" in second.stdout and str(root) in second.stdout
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 1 and np.isfinite(info["total_frames"])
