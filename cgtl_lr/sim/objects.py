"""Object spec files: composed primitives with per-part density, friction, colour and drag.

A spec is one YAML or JSON file (see datasets/objects/README.md for the format). Loading
validates every field and raises `ObjectSpecError` naming the file and the field, e.g.
``datasets/objects/seen/nut.yaml: parts[0].density: expected a number > 0 (kg/m^3), got -3``.
Mass, centre of mass and inertia are computed here from the parts, so a spec's physical
properties are known before MuJoCo ever sees it (and tests can compare the two).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from cgtl_lr.paths import objects_root
from cgtl_lr.sim.config import BinConfig

SHAPES = ("box", "sphere", "cylinder", "capsule", "ellipsoid")
FAMILIES = ("metal", "daily", "other")
SPEC_SUFFIXES = (".yaml", ".yml", ".json")
MAX_OBJECT_SIZE = BinConfig().inner_size  # a whole object must fit across the bin [m]


class ObjectSpecError(ValueError):
    """A spec file is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class Part:
    shape: str
    dims: tuple[float, ...]  # box: full edges (x, y, z); sphere: (r,); cylinder/capsule: (r, length)
    pos: tuple[float, float, float]
    euler_deg: tuple[float, float, float]
    density: float  # kg/m^3
    rgba: tuple[float, float, float, float]

    @property
    def mujoco_size(self) -> list[float]:
        """MuJoCo's geom size: half-sizes for boxes, half-lengths for cylinders/capsules."""
        if self.shape == "box":
            return [d / 2 for d in self.dims]
        if self.shape in ("cylinder", "capsule"):
            return [self.dims[0], self.dims[1] / 2, 0.0]
        if self.shape == "sphere":
            return [self.dims[0], 0.0, 0.0]
        return list(self.dims)  # ellipsoid radii

    @property
    def volume(self) -> float:
        if self.shape == "box":
            return float(np.prod(self.dims))
        if self.shape == "sphere":
            return 4.0 / 3.0 * math.pi * self.dims[0] ** 3
        if self.shape == "cylinder":
            return math.pi * self.dims[0] ** 2 * self.dims[1]
        if self.shape == "capsule":
            r, length = self.dims
            return math.pi * r**2 * length + 4.0 / 3.0 * math.pi * r**3
        return 4.0 / 3.0 * math.pi * float(np.prod(self.dims))

    @property
    def mass(self) -> float:
        return self.volume * self.density

    def rotation(self) -> np.ndarray:
        """The part's orientation in the object frame (MuJoCo's intrinsic xyz euler sequence)."""
        from scipy.spatial.transform import Rotation

        return Rotation.from_euler("XYZ", self.euler_deg, degrees=True).as_matrix()

    def support(self, directions: np.ndarray) -> np.ndarray:
        """How far the part reaches along each unit direction (N, 3) of the object frame [m]."""
        local = np.asarray(directions, float) @ self.rotation()  # components on the part's axes
        if self.shape == "box":
            reach = np.abs(local) @ (np.asarray(self.dims) / 2)
        elif self.shape == "sphere":
            reach = np.full(len(local), self.dims[0])
        elif self.shape == "ellipsoid":
            reach = np.sqrt(local**2 @ np.asarray(self.dims) ** 2)
        else:  # cylinder or capsule along the part's z
            r, length = self.dims
            along = np.abs(local[:, 2])
            side = r if self.shape == "capsule" else r * np.sqrt(np.clip(1 - along**2, 0, None))
            reach = along * length / 2 + side
        return np.asarray(directions, float) @ np.asarray(self.pos) + reach

    def half_extent(self) -> float:
        """Radius of a sphere around the part's own centre that contains it."""
        if self.shape == "box":
            return 0.5 * float(np.linalg.norm(self.dims))
        if self.shape in ("cylinder", "capsule"):
            r, length = self.dims
            return math.hypot(r, length / 2) + (r if self.shape == "capsule" else 0.0)
        return float(max(self.dims))


@dataclass(frozen=True)
class Aero:
    """Air drag F = -(k_linear + k_quadratic * |v|) v at the centre of mass."""

    k_linear: float  # N s/m
    k_quadratic: float  # N s^2/m^2


@dataclass(frozen=True)
class ObjectSpec:
    name: str
    family: str
    parts: tuple[Part, ...]
    friction: float
    aero: Aero
    description: str = ""
    source: str = ""  # the file it came from
    tags: tuple[str, ...] = field(default_factory=tuple)

    @property
    def mass(self) -> float:
        return float(sum(p.mass for p in self.parts))

    @property
    def center_of_mass(self) -> np.ndarray:
        masses = np.array([p.mass for p in self.parts])
        positions = np.array([p.pos for p in self.parts])
        return (masses[:, None] * positions).sum(0) / masses.sum()

    @property
    def size(self) -> float:
        """The object's largest width: its extent along the direction where it is longest [m]."""
        n = 2000  # a Fibonacci sphere of directions: the width is found within 0.1 %
        i = np.arange(n) + 0.5
        polar, azimuth = np.arccos(1 - 2 * i / n), np.pi * (1 + 5**0.5) * i
        u = np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar),
                      np.cos(polar)], axis=1)
        forward = np.max([p.support(u) for p in self.parts], axis=0)
        backward = np.max([p.support(-u) for p in self.parts], axis=0)
        return float(np.max(forward + backward))

    @property
    def bounding_radius(self) -> float:
        return float(max(np.linalg.norm(p.pos) + p.half_extent() for p in self.parts))


def _fail(source: str, path: str, expected: str, got: Any) -> None:
    raise ObjectSpecError(f"{source}: {path}: expected {expected}, got {got!r}")


def _number(source: str, path: str, value: Any, *, minimum: float | None = None,
            exclusive: bool = True, unit: str = "", maximum: float | None = None) -> float:
    bound = ""
    if minimum is not None:
        bound = f" {'>' if exclusive else '>='} {minimum:g}"
    if maximum is not None:
        bound += f" and <= {maximum:g}"
    expected = f"a number{bound}" + (f" ({unit})" if unit else "")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(source, path, expected, value)
    if minimum is not None and (value <= minimum if exclusive else value < minimum):
        _fail(source, path, expected, value)
    if maximum is not None and value > maximum:
        _fail(source, path, expected, value)
    return float(value)


def _vector(source: str, path: str, value: Any, n: int, *, unit: str = "",
            positive: bool = False) -> tuple[float, ...]:
    expected = f"a list of {n} {'positive ' if positive else ''}numbers" + (f" ({unit})" if unit else "")
    if not isinstance(value, (list, tuple)) or len(value) != n:
        _fail(source, path, expected, value)
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            _fail(source, f"{path}[{i}]", "a finite number" + (f" ({unit})" if unit else ""), v)
        if positive and v <= 0:
            _fail(source, f"{path}[{i}]", "a number > 0" + (f" ({unit})" if unit else ""), v)
        out.append(float(v))
    return tuple(out)


_SHAPE_FIELDS = {
    "box": ("size",),
    "sphere": ("radius",),
    "cylinder": ("radius", "length"),
    "capsule": ("radius", "length"),
    "ellipsoid": ("radii",),
}
_PART_KEYS = {"shape", "pos", "euler", "density", "color", "size", "radius", "length", "radii"}


def _parse_part(source: str, index: int, raw: Any) -> Part:
    where = f"parts[{index}]"
    if not isinstance(raw, dict):
        _fail(source, where, "a mapping with shape, dimensions, density", raw)
    unknown = set(raw) - _PART_KEYS
    if unknown:
        _fail(source, f"{where}.{sorted(unknown)[0]}", f"one of {sorted(_PART_KEYS)}", "unknown key")
    shape = raw.get("shape")
    if shape not in SHAPES:
        _fail(source, f"{where}.shape", f"one of {list(SHAPES)}", shape)
    for key in _SHAPE_FIELDS[shape]:
        if key not in raw:
            _fail(source, f"{where}.{key}", f"a value for a {shape} (m)", "missing")
    if shape == "box":
        dims = _vector(source, f"{where}.size", raw["size"], 3, unit="m, full edge lengths", positive=True)
    elif shape == "sphere":
        dims = (_number(source, f"{where}.radius", raw["radius"], minimum=0, unit="m"),)
    elif shape == "ellipsoid":
        dims = _vector(source, f"{where}.radii", raw["radii"], 3, unit="m", positive=True)
    else:
        dims = (
            _number(source, f"{where}.radius", raw["radius"], minimum=0, unit="m"),
            _number(source, f"{where}.length", raw["length"], minimum=0, unit="m"),
        )
    pos = _vector(source, f"{where}.pos", raw.get("pos", [0, 0, 0]), 3, unit="m")
    euler = _vector(source, f"{where}.euler", raw.get("euler", [0, 0, 0]), 3, unit="degrees")
    if "density" not in raw:
        _fail(source, f"{where}.density", "a number > 0 (kg/m^3)", "missing")
    density = _number(source, f"{where}.density", raw["density"], minimum=0, unit="kg/m^3",
                      maximum=25000)
    color = raw.get("color", [0.6, 0.6, 0.6])
    if not isinstance(color, (list, tuple)) or len(color) not in (3, 4):
        _fail(source, f"{where}.color", "a list of 3 or 4 numbers in [0, 1] (rgb[a])", color)
    rgba = []
    for i, c in enumerate(color):
        rgba.append(_number(source, f"{where}.color[{i}]", c, minimum=0, exclusive=False,
                            maximum=1))
    if len(rgba) == 3:
        rgba.append(1.0)
    return Part(shape, dims, pos, euler, density, tuple(rgba))  # type: ignore[arg-type]


_TOP_KEYS = {"name", "family", "description", "parts", "friction", "aero", "tags"}


def parse_object_spec(raw: Any, source: str = "<spec>") -> ObjectSpec:
    """Validate a spec already read into Python objects."""
    if not isinstance(raw, dict):
        _fail(source, "(top level)", "a mapping", type(raw).__name__)
    unknown = set(raw) - _TOP_KEYS
    if unknown:
        _fail(source, sorted(unknown)[0], f"one of {sorted(_TOP_KEYS)}", "unknown key")
    name = raw.get("name")
    if not isinstance(name, str) or not name or not name.replace("_", "").replace("-", "").isalnum():
        _fail(source, "name", "a non-empty identifier (letters, digits, _ or -)", name)
    family = raw.get("family", "other")
    if family not in FAMILIES:
        _fail(source, "family", f"one of {list(FAMILIES)}", family)
    parts_raw = raw.get("parts")
    if not isinstance(parts_raw, list) or not parts_raw:
        _fail(source, "parts", "a non-empty list of primitives", parts_raw)
    parts = tuple(_parse_part(source, i, p) for i, p in enumerate(parts_raw))
    friction = _number(source, "friction", raw.get("friction", 0.6), minimum=0, unit="sliding coefficient",
                       maximum=3)
    aero_raw = raw.get("aero", {})
    if not isinstance(aero_raw, dict):
        _fail(source, "aero", "a mapping with k_linear and k_quadratic", aero_raw)
    extra = set(aero_raw) - {"k_linear", "k_quadratic"}
    if extra:
        _fail(source, f"aero.{sorted(extra)[0]}", "k_linear or k_quadratic", "unknown key")
    aero = Aero(
        _number(source, "aero.k_linear", aero_raw.get("k_linear", 0.04), minimum=0, exclusive=False,
                unit="N s/m", maximum=1.0),
        _number(source, "aero.k_quadratic", aero_raw.get("k_quadratic", 0.01), minimum=0,
                exclusive=False, unit="N s^2/m^2", maximum=1.0),
    )
    tags = raw.get("tags", [])
    if not isinstance(tags, list) or not all(isinstance(t, str) for t in tags):
        _fail(source, "tags", "a list of strings", tags)
    description = raw.get("description", "")
    if not isinstance(description, str):
        _fail(source, "description", "a string", description)
    spec = ObjectSpec(name, family, parts, friction, aero, description, source, tuple(tags))
    if spec.size > MAX_OBJECT_SIZE:
        _fail(source, "parts", f"an object at most {MAX_OBJECT_SIZE:g} m across, all parts "
              f"together (the bin's inner width)", f"{spec.size:.3f} m")
    if not 0.005 <= spec.mass <= 0.5:
        _fail(source, "parts", "a total mass between 5 g and 500 g (check density and sizes)",
              f"{spec.mass * 1000:.1f} g")
    return spec


def load_object_spec(path: str | Path) -> ObjectSpec:
    path = Path(path)
    if path.suffix not in SPEC_SUFFIXES:
        raise ObjectSpecError(f"{path}: expected a .yaml, .yml or .json file")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ObjectSpecError(f"{path}: cannot read the spec file ({exc.strerror})") from exc
    try:
        raw = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        raise ObjectSpecError(f"{path}: not valid {path.suffix[1:].upper()}: {exc}") from exc
    return parse_object_spec(raw, str(path))


def resolve_object_set(name_or_path: str | Path, field: str = "scene.objects") -> Path:
    """An object-set name (`seen`, `unseen`) under datasets/objects/, or a directory or file.

    `field` is the flag or config field the user gave it as, for the error message.
    """
    candidate = Path(name_or_path)
    if candidate.exists():
        return candidate
    named = objects_root() / str(name_or_path)
    if named.is_dir():
        return named
    available = sorted(p.name for p in objects_root().iterdir() if p.is_dir()) if objects_root().is_dir() else []
    raise ObjectSpecError(
        f"{field}: expected an object-set name {available} or a path to spec files, "
        f"got {str(name_or_path)!r}"
    )


def load_object_set(name_or_path: str | Path, field: str = "scene.objects") -> list[ObjectSpec]:
    """All specs of a set, sorted by name (so a seed always picks the same objects)."""
    root = resolve_object_set(name_or_path, field)
    files = [root] if root.is_file() else sorted(
        p for p in root.iterdir() if p.suffix in SPEC_SUFFIXES
    )
    if not files:
        raise ObjectSpecError(f"{field}: {root}: no object spec files (.yaml, .yml, .json) found")
    specs = [load_object_spec(f) for f in files]
    names = [s.name for s in specs]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ObjectSpecError(f"{root}: name: expected unique object names, got duplicates {dupes}")
    return sorted(specs, key=lambda s: s.name)
