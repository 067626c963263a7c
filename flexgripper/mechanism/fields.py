"""How a mechanism file's fields are read: points, names, lists and the entries of a list
(a mapping each, its fields known, its name unique), each problem added under its path.
Shared by the description's parts (``description.py``) and the jaws (``jaws.py``)."""

from __future__ import annotations

import numpy as np

from ..errors import Problems
from ..validate import LENGTH_RANGE, shown

__all__ = ["vec", "within_reach", "check_name", "listed", "entries", "kind", "rigid_only"]

#: a rigid plate's overrides of what its outline gives (mass, centroid, inertia)
RIGID_ONLY = ("mass", "centroid", "inertia")


def kind(value) -> str:
    """What ``value`` is, for a message: a string's text, else its type (not its text: an
    alias-expanded nested list takes minutes and gigabytes to print)."""
    if isinstance(value, str):
        return repr(value) if value.strip() else "an empty string"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    return {list: "a list", dict: "a mapping", int: "a number", float: "a number"}.get(
        type(value), f"a {type(value).__name__}")


def vec(p: Problems, path: str, value, unit=False):
    if value is None:
        p.add(path, "is required")
        return None
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        p.add(path, f"must be a pair [x, y] of numbers, got {shown(value)}")
        return None
    if v.shape != (2,):
        p.add(path, f"must be a pair [x, y], got {shown(value)}")
        return None
    if not np.all(np.isfinite(v)):
        p.add(path, f"must be finite, got {shown(value)}")
        return None
    if unit:
        n = float(np.hypot(*v))
        if n == 0.0:
            p.add(path, "must not be the zero vector")
            return None
        v = v / n
    elif not within_reach(p, path, v):
        return None
    return v


def within_reach(p: Problems, path: str, points) -> bool:
    """Coordinates [m] of a flexure mechanism lie within LENGTH_RANGE's 1 m of the origin
    (beyond it a slip of units, and the geometry's products overflow)."""
    reach = LENGTH_RANGE[1]
    far = float(np.abs(points).max())
    if far > reach:
        p.add(path, f"coordinates must lie within {reach:g} m of the origin (SI: metres), "
                    f"got {far:g}")
        return False
    return True


def check_name(p: Problems, path: str, value, seen: set) -> str | None:
    if not isinstance(value, str) or not value.strip():
        p.add(path, f"must be a non-empty name, got {kind(value)}")
        return None
    if not all(c.isalnum() or c == "_" for c in value):
        p.add(path, f"{shown(value)}: use letters, digits and '_' only (it becomes a ROS joint "
                    f"name)")
        return None
    if value in seen:
        p.add(path, f"{shown(value)} is used twice")
        return None
    seen.add(value)
    return value


def listed(p: Problems, data: dict, key: str, required=True) -> list:
    v = data.get(key)
    if v is None:
        if required:
            p.add(key, "is required (a list)")
        return []
    if not isinstance(v, list):
        p.add(key, f"must be a list, got {type(v).__name__}")
        return []
    return v


def entries(p: Problems, key: str, items: list, fields=None, mapping: str = "must be a mapping",
            unknown: str = "is not a field"):
    """(path, entry, name) of each mapping in the list ``items`` of ``key``: an entry that is
    not a mapping is reported (``mapping``) and skipped, fields not in ``fields`` (when
    given) are reported (``unknown``), and the name is checked, unique in the list (None
    when it is not a good one)."""
    seen: set = set()
    for i, item in enumerate(items):
        path = f"{key}[{i}]"
        if not isinstance(item, dict):
            p.add(path, mapping)
            continue
        if fields is not None:
            for k in sorted(set(map(str, item)) - set(fields)):
                p.add(f"{path}.{k}", unknown)
        yield path, item, check_name(p, f"{path}.name", item.get("name"), seen)


def rigid_only(p: Problems, path: str, body: dict) -> dict:
    """An elastic body's entry without a rigid plate's overrides (:data:`RIGID_ONLY`), each
    one given refused: the body's FEM gives its mass and inertia."""
    for k in RIGID_ONLY:
        if body.get(k) is not None:
            p.add(f"{path}.{k}", "is a rigid plate's (body_model: rigid); an elastic body's "
                                 "(body_model: elastic, the default) follows from its "
                                 "outline's FEM: remove it, or set body_model: rigid")
    return {k: v for k, v in body.items() if k not in RIGID_ONLY}
