"""Same seed, same data: today's code reproduces the seed-0 reference (tests/data/reference_seed0.json,
from tests/reference_run.py), first recorded before the attempt loop was restructured.

Re-recorded on 2026-12-22 when the landing detector began following the object after its
touch-down (`ThrowConfig.landing_follow`): against the old reference only the landing's fields
(detected, pixel, position, landing error), the rewards computed from them, the evaluation's
rates and the new attempts.csv columns and `throw_truth` changed; every other value matched
within the tolerance below.

Re-recorded on 2026-12-22 again when throws began keeping where the held object's centre left
(`complementary_info.lever_offset` / `lever_velocity`) and their labels were computed from
there (cgtl_lr/physics/lever.py): against the reference before, only those two new features
and the labels range_error (3 values), lateral_error (3) and hindsight_speed (4) changed.

Re-recorded on 2026-12-22 a third time when evaluations began writing where each throw came
down and rested (attempts.csv's touchdown_dx/dy and rest_dx/dy/dz, throw_truth's misses,
bounce_outs and median_touchdown_offset): against the reference before, only those were new,
and every other value matched within the tolerance below.

Re-recorded on 2026-12-24 when the throw's release elevation went from 45 to 31 degrees
(`ThrowConfig.elevation_deg`; README, "A flatter release"): the evaluation's grasps, throws,
hits and rates stayed the same (7 grasps, 2 hits of 12 attempts); the throws' speeds, release
geometry, landings and the labels computed from them changed.

Re-recorded on 2026-12-24 again when attempts.csv gained `lever_forward` (the held centre's
offset ahead of the release point along the throw): with that column left out, every row of
attempts.csv and every other value is the same.

Re-recorded on 2026-12-24 a third time when the release changed (the fingers open 5 ms before
r, the tool cruises 15 mm past it and brakes over 0.10 m: `ThrowConfig.release_lead`,
`cruise_past_release`, `follow_through`; README, "Letting go while the tool cruises"): the
evaluation's grasps and throws stayed the same (7 of 12 attempts), hits went from 2 to 3; the
throws' wrench traces, releases, landings and labels changed, and what followed the first throw
in each bin (the wrench and mass readings of later attempts, the seventh grasp's object).
Re-recorded right after with MuJoCo's noslip solver on by default (`SceneConfig.
noslip_iterations` 5): every contact changes, so every value after the first drop may; the
evaluation's 12 attempts grasped 4 (7 before) and hit 2 of them.

Re-recorded on 2026-12-25 when attempts.csv gained `reference_speed` and `compensation_speed`
(what the policy commanded): with those two columns left out, every row of attempts.csv and
every other value is the same."""

import json
import math
from pathlib import Path

import pytest

from reference_run import reference

REFERENCE = Path(__file__).parent / "data" / "reference_seed0.json"
# The first reference was recorded on an AVX-512 Xeon, this one on a 2-vCPU AMD EPYC (AVX2).
# The two CPUs round floats differently: on 2026-12-21 every discrete value (outcomes,
# counts, objects, compartments) was the same, and 8 floats of positions moved, by at most
# 0.09 mm (a thrown object's rest position; a landing error by 0.03 mm). A changed scene,
# grasp or throw moves them by centimetres. On 2026-12-24 an AMD EPYC with AVX-512 against
# the AVX2 one: every discrete value the same again, and 16 floats moved, by at most 5.1 mm (a
# thrown sponge's rest position), 0.03 px (a landing pixel) and 6e-4 (a throw reward). The
# discrete values (outcomes, compartments, objects, counts) are what a changed behaviour moves.
FLOAT_REL_TOL = 1e-3
FLOAT_ABS_TOL = 1e-2


def _close(a, b, path: str) -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys {sorted(set(a) ^ set(b))} differ"
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), f"{path}: {len(a)} entries, expected {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=FLOAT_REL_TOL, abs_tol=FLOAT_ABS_TOL), f"{path}: {a} != {b}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


@pytest.mark.slow
def test_seed0_recording_and_evaluation_match_the_reference():
    expected = json.loads(REFERENCE.read_text())
    got = json.loads(json.dumps(reference(), sort_keys=True))
    _close(got["recording"], expected["recording"], "recording")
    # attempts.csv rows: compare the numbers, not their decimal text
    rows = lambda r: [[float(x) if x.replace(".", "").replace("-", "").replace("e", "").isdigit()  # noqa: E731
                       else x for x in line.split(",")] for line in r]
    _close(rows(got["evaluation"]["attempts_csv"]), rows(expected["evaluation"]["attempts_csv"]), "attempts.csv")
    _close(got["evaluation"]["metrics"], expected["evaluation"]["metrics"], "metrics.json")
