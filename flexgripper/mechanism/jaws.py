"""The jaws of a gripper: the faces an object can touch (``jaws:`` in the mechanism file).

Each jaw is a straight piece of a body's outline, and moves with one of the mechanism's
output points, whose (ux, uy, theta) it follows rigidly::

    jaws:
      - {name: jaw_r, output: C, face: [[0.075e-3, 8.9e-3], [0.075e-3, 9.71e-3]]}

The face's normal points out of its body, into the gap. The rigid transfer from the output
point keeps the contact's structural compliance (the lever, the hinges) and leaves the local
indentation to the contact law (Hertz's includes both bodies'), where it belongs: the motion
of the FEM field at a point force would be the log-singular one of a 2-D point load.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import Problems
from ..validate import shown
from .fields import entries, kind

__all__ = ["JawSpec", "parse_jaws"]


@dataclass(frozen=True)
class JawSpec:
    name: str
    body: str
    output: str                  # the output point the face moves with
    a: np.ndarray                # face ends [m]
    b: np.ndarray
    normal: np.ndarray           # unit, out of the body (into the gap)

    @property
    def tangent(self) -> np.ndarray:
        """The normal turned +90 degrees: the face's tangential direction."""
        return np.array([-self.normal[1], self.normal[0]])

    def foot(self, point) -> tuple[np.ndarray, float]:
        """The face point nearest ``point`` along the face, and where along it (0 at a, 1 at
        b; outside [0, 1] the point is beyond the face's ends)."""
        ab = self.b - self.a
        s = float(np.dot(np.asarray(point, float) - self.a, ab) / np.dot(ab, ab))
        return self.a + s * ab, s


def _on_edge(outline: np.ndarray, a, b, tol: float):
    """(edge index, outward normal) of the outline edge holding segment a-b, or None."""
    poly = np.asarray(outline, float)
    area2 = float(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1)
                         - np.roll(poly[:, 0], -1) * poly[:, 1]))
    for i in range(len(poly)):
        p, q = poly[i], poly[(i + 1) % len(poly)]
        e = q - p
        L = float(np.hypot(*e))
        if L == 0.0:
            continue
        d = e / L
        dist = [abs(float(d[0] * (x - p)[1] - d[1] * (x - p)[0])) for x in (a, b)]
        along = [float(np.dot(x - p, d)) for x in (a, b)]
        if max(dist) <= tol and min(along) >= -tol and max(along) <= L + tol:
            n = np.array([d[1], -d[0]]) if area2 > 0 else np.array([-d[1], d[0]])
            return i, n
    return None


def parse_jaws(p: Problems, items, bodies: dict, outputs: list) -> tuple:
    """The ``jaws`` list, checked: a name, an output point, and a face on that point's body's outline (every problem is added to
    ``p`` with its path)."""
    if items is None:
        return ()
    if not isinstance(items, list):
        p.add("jaws", f"must be a list, got {type(items).__name__}")
        return ()
    by_output = {o.name: o for o in outputs}
    out = []
    for path, j, name in entries(p, "jaws", items, ("name", "output", "face"),
                                 mapping="must be a mapping {name, output, face}",
                                 unknown="is not a jaw field (name, output, face)"):
        if name is None:
            continue
        out_name = j.get("output")
        if not isinstance(out_name, str):
            p.add(f"{path}.output", f"must be the name of an output ({', '.join(by_output)}), "
                                    f"got {kind(out_name)}")
            continue
        o = by_output.get(out_name)
        if o is None:
            p.add(f"{path}.output", f"no output named {shown(out_name)} (outputs: "
                                    f"{', '.join(by_output)})")
            continue
        face = j.get("face")
        try:
            ab = np.asarray(face, dtype=float)
        except (TypeError, ValueError, OverflowError):
            ab = None
        if ab is None or ab.shape != (2, 2) or not np.all(np.isfinite(ab)):
            p.add(f"{path}.face", f"must be two points [[x0, y0], [x1, y1]] [m], got {shown(face)}")
            continue
        size = float(np.hypot(*(ab[1] - ab[0])))
        if size == 0.0:
            p.add(f"{path}.face", "its two ends are the same point")
            continue
        body = bodies[o.body]
        hit = _on_edge(body.outline, ab[0], ab[1], 1e-6 * size)
        if hit is None:
            p.add(f"{path}.face", f"is not on an edge of {o.body!r}'s outline (the body of "
                                  f"output {o.name!r}): a jaw face is a piece of one edge")
            continue
        out.append(JawSpec(name, o.body, o.name, ab[0], ab[1], hit[1]))
    return tuple(out)
