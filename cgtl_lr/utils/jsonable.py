"""Values as strict JSON (dataclasses as objects, NaN as null, NumPy scalars as numbers), and
which fields of two such objects differ."""

from __future__ import annotations

import dataclasses
import math

import numpy as np


def jsonable(obj):
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return jsonable(obj.item())
    if isinstance(obj, float) and math.isnan(obj):
        return None
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return str(obj)


_ABSENT = object()  # a field one object lacks


def differences(before: dict, after: dict, prefix: str = "") -> list[str]:
    """The dotted names of the fields in which two JSON objects differ, nested objects field by
    field; a field only one of them has counts (a setting that did not exist yet differs)."""
    names = []
    for key in sorted(set(before) | set(after), key=str):
        a, b = before.get(key, _ABSENT), after.get(key, _ABSENT)
        if isinstance(a, dict) and isinstance(b, dict):
            names += differences(a, b, f"{prefix}{key}.")
        elif a != b:
            names.append(f"{prefix}{key}")
    return names

