"""A seed-0 recording and evaluation reduced to plain numbers, to compare runs of two versions.

`python tests/reference_run.py OUT.json` writes the reference that
tests/test_reference_run.py holds today's code against: every non-visual feature of every
frame of a small recording, sums of its lossless images (depth, masks, segmentation), and a heuristic evaluation's metrics and per-attempt rows.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

def _plain(value):
    arr = np.asarray(value)
    if arr.dtype == object:
        return [_plain(v) for v in value]
    if arr.dtype.kind == "f":
        return [None if not np.isfinite(x) else float(x) for x in arr.reshape(-1)]
    return arr.reshape(-1).tolist()


def recording_reference(root: Path) -> dict:
    import pandas as pd

    from cgtl_lr.datasets import schema as S
    from cgtl_lr.datasets.loading import load_attempts
    from cgtl_lr.recorders.config import DatasetRecordConfig, EpisodeConfig, RecordConfig
    from cgtl_lr.recorders.recorder import record
    from cgtl_lr.sim.config import SceneConfig

    cfg = RecordConfig(dataset=DatasetRecordConfig(repo_id="local/reference", root=str(root), num_episodes=2),
                       episode=EpisodeConfig(max_attempts=5), scene=SceneConfig(num_objects=4),
                       seed=0, progress=False)
    record(cfg)
    files = sorted((root / "data").glob("chunk-*/file-*.parquet"))
    data = pd.concat([pd.read_parquet(f) for f in files]).sort_values("index")
    spec = S.load_spec()
    frames = []
    visual = [k for k, f in spec.features.items() if f.is_visual]
    for _, row in data.iterrows():
        frames.append({k: _plain(row[k]) for k in data.columns
                       if k not in visual and k not in ("task_index",)})
    attempts = load_attempts(root, [], videos=[S.DEPTH], images=[S.GRASP_MASK, "sim.segmentation"])
    # Per image: the sum of its values and its non-zero pixels (renders may differ by a level
    # between machines; a changed scene or grasp changes these by far more).
    images = {k: [[float(np.asarray(a, np.float64).sum()), int(np.count_nonzero(a))] for a in attempts.images[k]]
              for k in attempts.images}
    return {"frames": frames, "images": images}


def evaluation_reference(out: Path) -> dict:
    from cgtl_lr.evaluation.runner import EvalConfig, EvalSettings, evaluate

    # max_failures_in_a_row=0: the protocol the reference was recorded with (bins refilled only
    # when empty); the rule that refills a stuck bin has its own test (test_record.py).
    metrics = evaluate(EvalConfig(eval=EvalSettings(split="seen", rounds=2, attempts=6, max_failures_in_a_row=0),
                                  output_dir=str(out), seed=0, progress=False))
    metrics = json.loads((out / "metrics.json").read_text())
    metrics.pop("seconds", None)
    rows = (out / "attempts.csv").read_text().splitlines()
    return {"metrics": metrics, "attempts_csv": rows}


def reference() -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        return {"recording": recording_reference(tmp / "rec"), "evaluation": evaluation_reference(tmp / "eval")}


if __name__ == "__main__":
    import cgtl_lr  # noqa: F401

    Path(sys.argv[1]).write_text(json.dumps(reference(), indent=0, sort_keys=True))
