"""Evaluation splits: which objects are in the bin and where the box stands (paper IV-C..E).

    seen          the training objects (datasets/objects/seen), the box where it was trained
    unseen        objects never trained on (datasets/objects/unseen), same box
    new_position  seen objects, the box moved 10 cm outward along y (paper Table III)
    far_position  seen objects, the box moved 30 cm outward: throws beyond the UR3's speed limits,
                  where only where an object is held can make it land farther (paper Fig. 8)
    custom        a user's object spec files (a directory, an object-set name or spec files
                  separated by commas) and box pose (offset and yaw)
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

from cgtl_lr.sim.config import SceneConfig
from cgtl_lr.sim.objects import ObjectSpec, load_object_set, load_object_spec

SPLITS = ("seen", "unseen", "new_position", "far_position", "custom")

NEW_POSITION_OFFSET = (0.0, 0.10)
FAR_POSITION_OFFSET = (0.0, 0.30)


@dataclass
class Split:
    name: str
    objects: list[ObjectSpec]
    scene: SceneConfig

    def describe(self) -> dict:
        return {"split": self.name, "objects": [o.name for o in self.objects],
                "box_center": [b + o for b, o in zip(self.scene.box.center, self.scene.box_offset)],
                "box_yaw_deg": self.scene.box.yaw_deg}


def load_objects(spec: str) -> list[ObjectSpec]:
    """Objects from an object-set name, a directory, one spec file, or spec files joined by ','."""
    parts = [p.strip() for p in spec.split(",") if p.strip()]
    if len(parts) > 1:
        specs = [load_object_spec(Path(p)) for p in parts]
        return sorted(specs, key=lambda s: s.name)
    return load_object_set(parts[0] if parts else spec)


def make_split(name: str, scene: SceneConfig | None = None, *, objects: str | None = None,
               box_offset: tuple[float, float] | None = None,
               box_yaw_deg: float | None = None) -> Split:
    """The scene and object pool of split `name` (on top of `scene`, the default cell)."""
    if name not in SPLITS:
        raise ValueError(f"eval.split: expected one of {list(SPLITS)}, got {name!r}")
    scene = copy.deepcopy(scene or SceneConfig())
    if name != "custom" and (objects is not None or box_offset is not None or box_yaw_deg is not None):
        raise ValueError(f"eval.objects / eval.box_offset / eval.box_yaw_deg: only for "
                         f"--eval.split=custom; the {name!r} split fixes its objects and box")
    if name == "custom":
        if objects is None:
            raise ValueError("eval.objects: --eval.split=custom needs the objects: an object-set "
                             "name, a directory of spec files, or spec files separated by commas")
        pool = load_objects(objects)
        if box_offset is not None:
            if len(box_offset) != 2:
                raise ValueError(f"eval.box_offset: expected [dx, dy] in metres, got {box_offset!r}")
            scene.box_offset = (float(box_offset[0]), float(box_offset[1]))
        if box_yaw_deg is not None:
            scene.box.yaw_deg = float(box_yaw_deg)
    else:
        pool = load_object_set("unseen" if name == "unseen" else "seen")
        scene.box_offset = {"new_position": NEW_POSITION_OFFSET,
                            "far_position": FAR_POSITION_OFFSET}.get(name, (0.0, 0.0))
    scene.num_objects = min(scene.num_objects, len(pool))
    return Split(name, pool, scene)
