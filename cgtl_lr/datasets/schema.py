"""The grasp-throw dataset contract, read from `datasets/specs/cgtl_grasp_throw.yaml`.

The spec file is the single source of truth: the recorder builds its LeRobot features from
it, `cgtl-dataset validate` checks datasets against it, and the dataset card is written
from it. Feature keys the learners use are also named here as constants.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import yaml

from cgtl_lr.paths import config_root

SPEC_PATH = Path("datasets") / "specs" / "cgtl_grasp_throw.yaml"

# Feature keys (LeRobot naming).
COLOR = "observation.images.color"
DEPTH = "observation.images.depth"
LANDING_BEFORE = "observation.images.landing_before"
LANDING_AFTER = "observation.images.landing_after"
WRENCH = "observation.wrench"
WRENCH_TARE = "observation.wrench_tare"
MASS = "observation.mass"
TARGET = "observation.target"
GRASP_MASK = "observation.grasp_mask"
THROW_WRENCH = "observation.throw_wrench"
ACTION = "action"
REFERENCE_SPEED = "action.reference_speed"
COMPENSATION_SPEED = "action.compensation_speed"
LANDING_PIXEL = "landing.pixel"
LANDING_POSITION = "landing.position"
LANDING_DETECTED = "landing.detected"
TOUCHDOWN_POSITION = "landing.touchdown_position"
TOUCHDOWN_DETECTED = "landing.touchdown_detected"
GRASP_SUCCESS = "grasp.success"
THROW_SUCCESS = "throw.success"
REWARD = "next.reward"
DONE = "next.done"
THROW_REWARD = "complementary_info.throw_reward"
LANDING_ERROR = "complementary_info.landing_error"
VALID = "complementary_info.valid"
THROWN = "complementary_info.thrown"
OVERSPEED = "complementary_info.overspeed"
EXECUTED_SPEED = "complementary_info.executed_speed"
RELEASE_POSITION = "complementary_info.release_position"
RELEASE_DISTANCE = "complementary_info.release_distance"
RELEASE_HEIGHT = "complementary_info.release_height"
RELEASE_ANGLE = "complementary_info.release_angle"
AZIMUTH = "complementary_info.azimuth"
TARGET_COMPARTMENT = "complementary_info.target_compartment"
GRASP_POSITION = "complementary_info.grasp_position"
GRASP_ANGLE = "complementary_info.grasp_angle"
RANGE_ERROR = "complementary_info.range_error"
LATERAL_ERROR = "complementary_info.lateral_error"
HINDSIGHT_SPEED = "complementary_info.hindsight_speed"
LEVER_OFFSET = "complementary_info.lever_offset"
LEVER_VELOCITY = "complementary_info.lever_velocity"
SIM_PREFIX = "sim."
OBJECTS_FILE = Path("meta") / "cgtl_objects.json"
CELL_FILE = Path("meta") / "cgtl_cell.json"  # camera models and box layout of the recording cell
SCHEMA_FILE = Path("meta") / "cgtl_schema.json"


@dataclass(frozen=True)
class FeatureSpec:
    key: str
    dtype: str
    shape: tuple[int, ...]
    unit: str | tuple[str, ...]
    source: str  # "robot" or "sim"
    description: str
    names: tuple[str, ...] | None = None
    nan_when: str | None = None  # when the value may be NaN (documentation)
    nan_unless: str | None = None  # boolean feature that is false wherever the value is NaN
    depth: bool = False
    optional: bool = False  # datasets recorded before it was added may lack it

    @property
    def nan_allowed(self) -> bool:
        return self.nan_when is not None

    @property
    def required(self) -> bool:
        return self.source == "robot" and not self.optional

    @property
    def is_visual(self) -> bool:
        return self.dtype in ("video", "image")

    def lerobot_feature(self) -> dict:
        """The entry for LeRobotDataset.create(features=...)."""
        feature: dict = {"dtype": self.dtype, "shape": self.shape, "unit": self.unit_json,
                         "description": self.description, "source": self.source}
        if self.is_visual:
            feature["names"] = ["height", "width", "channels"]
        else:
            feature["names"] = list(self.names) if self.names else None
        if self.depth:
            feature["info"] = {"is_depth_map": True}
        return feature

    @property
    def unit_json(self) -> str | list[str]:
        return list(self.unit) if isinstance(self.unit, tuple) else self.unit


@dataclass(frozen=True)
class DatasetSpec:
    name: str
    version: int
    fps: int
    robot_type: str
    task: str
    features: dict[str, FeatureSpec]

    def lerobot_features(self, include_sim: bool = True) -> dict:
        return {k: f.lerobot_feature() for k, f in self.features.items()
                if include_sim or f.required}

    @property
    def required(self) -> dict[str, FeatureSpec]:
        return {k: f for k, f in self.features.items() if f.required}

    def markdown_table(self) -> str:
        rows = ["| feature | dtype | shape | unit | source | meaning |", "|---|---|---|---|---|---|"]
        for f in self.features.values():
            unit = ", ".join(f.unit) if isinstance(f.unit, tuple) else f.unit
            nan = f" NaN when {f.nan_when}." if f.nan_when else ""
            rows.append(f"| `{f.key}` | {f.dtype} | {list(f.shape)} | {unit} | {f.source} | "
                        f"{f.description}{nan} |")
        return "\n".join(rows)


def _as_tuple(value):
    return tuple(value) if isinstance(value, list) else value


def parse_spec(raw: dict, source: str = "spec") -> DatasetSpec:
    features = {}
    for key, f in raw["features"].items():
        try:
            features[key] = FeatureSpec(
                key=key, dtype=f["dtype"], shape=tuple(int(s) for s in f["shape"]),
                unit=_as_tuple(f["unit"]), source=f["source"], description=f["description"],
                names=_as_tuple(f.get("names")), nan_when=f.get("nan_when"),
                nan_unless=f.get("nan_unless"), depth=bool(f.get("depth", False)),
                optional=bool(f.get("optional", False)),
            )
        except KeyError as exc:
            raise ValueError(f"{source}: features.{key}: missing field {exc.args[0]!r}") from exc
    return DatasetSpec(raw["name"], int(raw["version"]), int(raw["fps"]), raw["robot_type"],
                       raw["task"], features)


@lru_cache(maxsize=4)
def load_spec(path: str | None = None) -> DatasetSpec:
    spec_path = Path(path) if path else config_root() / SPEC_PATH
    with open(spec_path) as f:
        return parse_spec(yaml.safe_load(f), str(spec_path))
