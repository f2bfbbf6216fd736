"""Evaluation splits: which objects are in the bin and where the box stands (paper IV-C..E).

    seen          the training objects (datasets/objects/seen), the box where it was trained
    unseen        objects never trained on (datasets/objects/unseen), same box
    new_position  seen objects, the box moved 10 cm outward along y (paper Table III)
    far_position  seen objects, the box moved 30 cm outward: throws beyond the UR3's speed limits,
                  where only where an object is held can make it land farther (paper Fig. 8)
    custom        a user's object spec files (a directory, an object-set name or spec files
                  separated by commas) and box pose (offset and yaw)

Every split's box pose is checked against the cell (`check_box_pose`): finite, clear of the
workbench, and near enough that a drag-free throw into its nearest compartment needs no more
than the UR3's fastest throw. Farther compartments may still need more (the far position's
do, with drag): those throws run at the arm's limit and are flagged `overspeed`.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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
    return load_object_set(parts[0] if parts else spec, field="eval.objects")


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
            scene.box_offset = _finite_numbers("eval.box_offset", box_offset, 2, "[dx, dy] in metres")
        if box_yaw_deg is not None:
            scene.box.yaw_deg = _finite_numbers("eval.box_yaw_deg", [box_yaw_deg], 1, "degrees")[0]
        check_box_pose(scene, "eval.box_offset" if box_offset is not None else "scene.box_offset",
                       "eval.box_yaw_deg" if box_yaw_deg is not None else "scene.box.yaw_deg")
    else:
        pool = load_object_set("unseen" if name == "unseen" else "seen")
        scene.box_offset = {"new_position": NEW_POSITION_OFFSET,
                            "far_position": FAR_POSITION_OFFSET}.get(name, (0.0, 0.0))
        check_box_pose(scene, f"scene.box.center (with the {name} split's offset)",
                       "scene.box.yaw_deg", centre_field=True)
    scene.num_objects = min(scene.num_objects, len(pool))
    return Split(name, pool, scene)


def _finite_numbers(field: str, values, n: int, unit: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        out = ()
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{field}: expected {'a finite number' if n == 1 else f'{n} finite numbers'} "
                         f"({unit}), got {values[0] if n == 1 and len(values) == 1 else values!r}")
    return out


def check_box_pose(scene: SceneConfig, offset_field: str = "scene.box_offset",
                   yaw_field: str = "scene.box.yaw_deg", *, centre_field: bool = False) -> None:
    """Raise ValueError naming `offset_field` and the allowed range if the box cannot be used.

    The box must be finite, stand clear of the workbench's footprint, and have a compartment
    a drag-free throw reaches within the UR3's fastest throw (`BoxRegion`). With
    `centre_field`, `offset_field` names the box centre (the split fixes the offset) and the
    value and the range are given as the centre.
    """
    offset = _finite_numbers(offset_field, scene.box_offset, 2, "[dx, dy] in metres")
    yaw = _finite_numbers(yaw_field, [scene.box.yaw_deg], 1, "degrees")[0]
    centre = _finite_numbers("scene.box.center", scene.box.center, 2, "[x, y] in metres")
    region = BoxRegion(scene)
    problem = region.problem(offset, yaw)
    if problem:
        # The centre c that puts the box where offset o would is c = centre + o - offset.
        shift = tuple(c - o for c, o in zip(centre, offset)) if centre_field else None
        shown = list(centre) if centre_field else list(offset)
        raise ValueError(f"{offset_field}: {shown} {problem}; "
                         f"{region.allowed_range(offset, yaw, yaw_field, shift)}")


class BoxRegion:
    """Where the cell's box may stand: clear of the workbench, its nearest compartment in range.

    Everything comes from the cell itself: the workbench geom of scene.xml, the box layout of
    the scene config, the throw primitive's release geometry and the UR3's joint speeds.
    """

    def __init__(self, scene: SceneConfig):
        from cgtl_lr.sim.cell import build_cell
        from cgtl_lr.sim.simulator import GraspThrowSimulator

        self.scene = copy.deepcopy(scene)
        cell = build_cell(self.scene, [], np.random.default_rng(0))  # no objects: compiles in ms
        bench = cell.model.geom("workbench")
        self.bench_low = (bench.pos[:2] - bench.size[:2]).copy()
        self.bench_high = (bench.pos[:2] + bench.size[:2]).copy()
        self.tcp_offset = cell.tcp_offset
        self.sim = GraspThrowSimulator(self.scene, objects=[])  # only its throw geometry is used

    def layout(self, offset, yaw_deg: float):
        from cgtl_lr.sim.cell import box_layout

        scene = copy.deepcopy(self.scene)
        scene.box_offset, scene.box.yaw_deg = tuple(offset), yaw_deg
        return box_layout(scene)

    def overlaps_bench(self, layout) -> bool:
        """Whether the box's footprint (a rotated rectangle) overlaps the workbench's."""
        c, s = math.cos(layout.yaw), math.sin(layout.yaw)
        sx, sy = layout.outer_size
        axes = np.array([[c, s], [-s, c]])
        corners = layout.center + np.array([[i * sx / 2, j * sy / 2] for i in (-1, 1)
                                            for j in (-1, 1)]) @ axes
        bench = np.array([[x, y] for x in (self.bench_low[0], self.bench_high[0])
                          for y in (self.bench_low[1], self.bench_high[1])])
        for axis in (np.array([1.0, 0.0]), np.array([0.0, 1.0]), *axes):  # separating axes
            a, b = corners @ axis, bench @ axis
            if a.max() <= b.min() + 1e-9 or b.max() <= a.min() + 1e-9:
                return False
        return True

    def ideal_speed(self, target) -> float:
        """The drag-free release speed toward `target`: PE-AD at k = 0 [m/s] (NaN: none)."""
        from cgtl_lr.physics import release_speed

        geo = self.sim.throw_geometry(target)
        return float(release_speed(geo["distance"], geo["height"], 1.0, 0.0, geo["elevation"]))

    def nearest_throw_speed(self, layout) -> float:
        """The drag-free release speed into the box's nearest compartment [m/s] (NaN: none)."""
        speeds = [self.ideal_speed(layout.compartment_center(i)) for i in range(layout.num_compartments)]
        finite = [v for v in speeds if math.isfinite(v)]
        return min(finite) if finite else math.nan

    @functools.cached_property
    def max_speed(self) -> float:
        """The UR3's fastest throw [m/s]: the same toward every azimuth (the whole throw turns
        with the shoulder pan joint), so it is computed once, toward the scene's box."""
        centre = self.layout(self.scene.box_offset, self.scene.box.yaw_deg).center
        return self.fastest_throw(math.atan2(centre[1], centre[0]))

    def fastest_throw(self, azimuth: float) -> float:
        """The UR3's fastest throw along the throw primitive's line toward `azimuth` [m/s].

        The arm starts at the same p0 pose the simulator's throw takes (the wrist cocked back
        by the wind-up angle, fingers across the throw) and the joint speeds bound dq/ds.
        """
        from cgtl_lr.sim import planning
        from cgtl_lr.sim.simulator import HOME_Q

        t, scene = self.scene.throw, self.scene
        t.check()
        direction = np.array([math.cos(azimuth), math.sin(azimuth)])
        p0 = np.array([*(t.p0_radius * direction), t.p0_height])
        seed = HOME_Q.copy()
        seed[0] += azimuth - math.atan2(scene.bin.center[1], scene.bin.center[0])
        fastest = []
        for sign in (1.0, -1.0):
            rot = planning.top_down_rotation(azimuth + sign * math.pi / 2,
                                             math.radians(t.wind_up_deg), azimuth + math.pi / 2)
            try:
                q = planning.solve_pose(planning.pose(rot, p0), [seed], self.tcp_offset)
                plan = planning.plan_throw(
                    q, p0, azimuth, 1.0, elevation=math.radians(t.elevation_deg),
                    release_distance=t.release_distance, acceleration_fraction=t.acceleration_fraction,
                    follow_through=t.follow_through, cruise_past=t.cruise_past_release, max_speed=t.max_speed,
                    dt=scene.timestep,
                    tool_offset=self.tcp_offset)
            except planning.PlanningError:
                continue
            fastest.append(min(plan.max_feasible_speed, t.max_speed))
        return min(fastest) if fastest else 0.0

    def problem(self, offset, yaw_deg: float) -> str | None:
        """What is wrong with the box at `offset` and `yaw_deg`, or None."""
        layout = self.layout(offset, yaw_deg)
        if self.overlaps_bench(layout):
            (x0, y0), (x1, y1) = self.bench_low, self.bench_high
            return (f"puts the box (centre {_xy(layout.center)} m) over the workbench's footprint "
                    f"(x {x0:.2f}..{x1:.2f} m, y {y0:.2f}..{y1:.2f} m)")
        needed = self.nearest_throw_speed(layout)
        if not needed <= self.max_speed:
            return (f"puts the box (centre {_xy(layout.center)} m) out of throwing range: its nearest "
                    f"compartment needs a drag-free throw of {needed:.2f} m/s, the UR3's joint speeds "
                    f"allow {self.max_speed:.2f} m/s")
        return None

    def allowed_range(self, offset, yaw_deg: float, yaw_field: str,
                      shift: tuple[float, float] | None = None) -> str:
        """The dy (or else dx) that would do at the given dx (dy) and yaw, as text.

        With a `shift` (the box centre), the range is of the centre's x or y instead.
        """
        names = ("dx", "dy") if shift is None else ("x", "y")
        shift = shift or (0.0, 0.0)
        for axis in (1, 0):
            intervals = self._scan(offset, yaw_deg, axis)
            if intervals:
                fixed = f"{names[1 - axis]} = {offset[1 - axis] + shift[1 - axis]:g} m"
                spans = " or ".join(f"[{a + shift[axis]:.2f}, {b + shift[axis]:.2f}]"
                                    for a, b in intervals)
                return (f"with {fixed} and {yaw_field} = {yaw_deg:g}, expected {names[axis]} "
                        f"in {spans} m")
        return f"expected the cell's own box pose (offset [0, 0]) at {yaw_field} = 0"

    def _scan(self, offset, yaw_deg: float, axis: int, step: float = 0.01, span: float = 3.0):
        values = np.round(np.arange(-span, span + step / 2, step), 6)
        good = []
        for v in values:
            trial = list(offset)
            trial[axis] = float(v)
            good.append(self.problem(trial, yaw_deg) is None)
        intervals, start, last = [], None, None
        for v, ok in zip(values, good):
            if ok:
                start = v if start is None else start
                last = v
            elif start is not None:
                intervals.append((start, last))
                start = None
        if start is not None:
            intervals.append((start, last))
        return intervals


def _xy(point) -> str:
    return f"({point[0]:.2f}, {point[1]:.2f})"
