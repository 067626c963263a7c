"""Where an elastic body meets the rest: its faces, straight pieces of its outline.

A body is loaded only through rigid faces (``fem2d.plane``), each one a piece of one edge of
its outline:

- a hinge's end face, across the hinge at its start (first body) or end (second body), as
  wide as the profile there;
- an actuator's face on the body it pushes: the edge through the actuator's point, centred
  on it, as wide as that edge allows (a piezo stack pushes with its whole end);
- the reaction face on the reaction body: the same width on the nearest edge of that body;
- the clamp of a grounded body: the piece of outline held by the frame (``clamp`` in the
  file, or by default the body's longest edge that no other face touches).

A face that does not lie on its body's outline is refused with the names, before any mesh is
made: the elastic model needs the hinge to end on material.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import Problems

__all__ = ["Face", "body_faces", "check_faces", "on_edge"]


@dataclass(frozen=True)
class Face:
    """A straight piece a-b of a body's outline [m]. role: hinge | actuator | reaction |
    clamp; name: the hinge's or actuator's name ('clamp' for the clamp)."""

    name: str
    role: str
    a: np.ndarray
    b: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.a + self.b)

    @property
    def width(self) -> float:
        return float(np.hypot(*(self.b - self.a)))

    @property
    def label(self) -> str:
        return self.name if self.role in ("hinge", "clamp") else f"{self.name}.{self.role}"


def _edges(outline):
    o = np.asarray(outline, dtype=float)
    return o, np.roll(o, -1, axis=0)


def on_edge(outline, point, tol: float):
    """(edge index, a, b) of the outline edge within ``tol`` of ``point``, or None."""
    a, b = _edges(outline)
    d = b - a
    L2 = (d * d).sum(axis=1)
    s = np.clip(((point - a) * d).sum(axis=1) / L2, 0.0, 1.0)
    gap = np.hypot(*(a + s[:, None] * d - point).T)
    k = int(np.argmin(gap))
    return (k, a[k], b[k]) if gap[k] <= tol else None


def _snap(outline, centre, half, tangent, tol):
    """The face centre +- half tangent, moved onto one outline edge, or None. The centre
    moves along the edge's normal only, and an end beyond the edge's vertex (within tol)
    becomes the vertex: a mirror-image face stays the mirror image to the last bit."""
    hit = on_edge(outline, centre, tol)
    if hit is None:
        return None
    k, a, b = hit
    L = float(np.hypot(*(b - a)))
    e = (b - a) / L
    if abs(abs(float(e @ tangent)) - 1.0) > 1e-6:
        return None
    n = np.array([-e[1], e[0]])
    if n[0] == 0.0 or n[1] == 0.0:          # an axis-parallel edge: its fixed coordinate
        c = np.where(n != 0.0, a, centre)
    else:
        c = centre - float((centre - a) @ n) * n
    ends = []
    for q in (c - half * e, c + half * e):
        s = float((q - a) @ e)
        if s < -tol or s > L + tol:
            return None
        ends.append(a.copy() if s <= 0.0 else b.copy() if s >= L else q)
    return ends[0], ends[1]


def _hinge_faces(p: Problems, body, hinges) -> list:
    out = []
    for i, h in enumerate(hinges):
        for k in (0, 1):
            if h.bodies[k] != body.name:
                continue
            centre = h.start if k == 0 else h.end
            half = 0.5 * float(h.profile.t(0.0 if k == 0 else h.profile.length))
            tangent = np.array([-h.direction[1], h.direction[0]])
            ends = _snap(body.outline, centre, half, tangent, 1e-3 * half)
            if ends is None:
                label = "start" if k == 0 else "end"
                p.add(f"hinges[{i}].position",
                      f"hinge {h.name!r}: its {label} face (centre ({centre[0]:.6g}, "
                      f"{centre[1]:.6g}) m, {2 * half:.4g} m wide across the hinge) is not "
                      f"a piece of one edge of body {body.name!r}'s outline; with body_model "
                      f"elastic a hinge must end on the body's edge (or set body_model: "
                      f"rigid)")
                continue
            out.append(Face(h.name, "hinge", *ends))
    return out


def _actuator_faces(p: Problems, body, actuators, bodies) -> list:
    out = []
    for i, act in enumerate(actuators):
        if act.body == body.name:
            hit = on_edge(body.outline, act.point, 1e-9 + 1e-6 * _size(body))
            if hit is None:
                p.add(f"actuators[{i}].point",
                      f"actuator {act.name!r}: ({act.point[0]:.6g}, {act.point[1]:.6g}) m is "
                      f"not on body {body.name!r}'s outline; with body_model elastic a force "
                      f"needs an edge to push on (or set body_model: rigid)")
                continue
            face = _centred(act.point, hit)
            if face is None:
                p.add(f"actuators[{i}].point", f"actuator {act.name!r}: the point is a "
                      f"corner of body {body.name!r}; put it inside an edge")
                continue
            out.append(Face(act.name, "actuator", *face))
        if act.reaction_body == body.name:
            own = on_edge(bodies[act.body].outline, act.point, 1e-9 + 1e-6 * _size(body))
            width = _centred(act.point, own) if own is not None else None
            half = 0.5 * float(np.hypot(*(width[1] - width[0]))) if width else 0.0
            q = _nearest(body.outline, act.point)
            hit = on_edge(body.outline, q, 1e-12 + 1e-9 * _size(body))
            face = _centred(q, hit, half) if hit is not None and half > 0 else None
            if face is None:
                p.add(f"actuators[{i}].reaction_body",
                      f"actuator {act.name!r}: no edge of body {body.name!r} near "
                      f"({act.point[0]:.6g}, {act.point[1]:.6g}) m takes the reaction")
                continue
            out.append(Face(act.name, "reaction", *face))
    return out


def _size(body) -> float:
    o = np.asarray(body.outline)
    return float(np.ptp(o, axis=0).max())


def _nearest(outline, point):
    a, b = _edges(outline)
    d = b - a
    s = np.clip(((point - a) * d).sum(axis=1) / (d * d).sum(axis=1), 0.0, 1.0)
    q = a + s[:, None] * d
    return q[int(np.argmin(np.hypot(*(q - point).T)))]


def _centred(point, hit, half: float | None = None):
    """The piece of edge ``hit`` centred on ``point``, half-width ``half`` (at most what the
    edge allows), or None at a corner."""
    _, a, b = hit
    L = float(np.hypot(*(b - a)))
    e = (b - a) / L
    s = float((point - a) @ e)
    room = min(s, L - s)
    if half is not None:
        room = min(room, half)
    if room <= 1e-9 * L:
        return None
    c = a + s * e
    return c - room * e, c + room * e


def _clamp(p: Problems, index: int, body, faces) -> list:
    if not body.grounded:
        return []
    if body.clamp is not None:
        a, b = np.asarray(body.clamp[0], float), np.asarray(body.clamp[1], float)
        tangent = (b - a) / max(np.hypot(*(b - a)), 1e-300)
        ends = _snap(body.outline, 0.5 * (a + b), 0.5 * np.hypot(*(b - a)), tangent,
                     1e-9 + 1e-6 * _size(body))
        if ends is None:
            p.add(f"bodies[{index}].clamp", f"body {body.name!r}: the clamp must be a piece of "
                                            f"one edge of its outline")
            return []
        return [Face("clamp", "clamp", *ends)]
    a, b = _edges(body.outline)
    order = np.argsort(-np.hypot(*(b - a).T), kind="stable")
    for k in order:
        if not any(on_edge(np.array([a[k], b[k]]), f.centre, 1e-9 + 1e-6 * _size(body))
                   for f in faces):
            return [Face("clamp", "clamp", a[k].copy(), b[k].copy())]
    p.add(f"bodies[{index}]", f"grounded body {body.name!r}: every edge carries a face; give "
                              f"it a clamp: [[x0, y0], [x1, y1]]")
    return []


def _overlaps(p: Problems, body, faces) -> None:
    for i, f in enumerate(faces):
        for g in faces[i + 1:]:
            if any(np.array_equal(x, y) for x in (f.a, f.b) for y in (g.a, g.b)):
                p.add("bodies", f"body {body.name!r}: the faces of {f.label} and {g.label} "
                                f"meet at a corner of its outline; move one off the corner")
                continue
            e = (f.b - f.a) / f.width
            if abs(abs(float((g.b - g.a) @ e) / g.width) - 1.0) > 1e-9:
                continue
            r = g.centre - f.a
            if abs(float(e[0] * r[1] - e[1] * r[0])) > 1e-9 * f.width:
                continue
            s = sorted([float((g.a - f.a) @ e), float((g.b - f.a) @ e)])
            if s[0] < f.width - 1e-12 and s[1] > 1e-12:
                p.add("bodies", f"body {body.name!r}: the faces of {f.label} and {g.label} "
                                f"overlap on its outline")


def body_faces(spec, body) -> list:
    """The faces of one body of a validated mechanism (hinges, actuators, clamp)."""
    p = Problems("mechanism")
    faces = _faces(p, spec.bodies.index(body), body, spec.hinges, spec.actuators,
                   {b.name: b for b in spec.bodies})
    p.raise_if_any()
    return faces


def _faces(p, index, body, hinges, actuators, bodies) -> list:
    faces = _hinge_faces(p, body, hinges) + _actuator_faces(p, body, actuators, bodies)
    faces += _clamp(p, index, body, faces)
    _overlaps(p, body, faces)
    return faces


def check_faces(p: Problems, bodies, hinges, actuators) -> None:
    """Add a problem for every face that is not a piece of its body's edge."""
    by_name = {b.name: b for b in bodies}
    for i, body in enumerate(bodies):
        _faces(p, i, body, hinges, actuators, by_name)
