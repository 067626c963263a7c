"""The mesh of one elastic body: its outline and its hinges' end stubs, one piece.

The body's FEM domain is its outline fused with the stub of every hinge that ends on it
(:mod:`.stubs`), and its faces are the hinges' cuts, the actuator and reaction faces and the
clamp. Elements follow the faces (h = width / FACE_DIVISIONS growing at 0.3 per unit
distance) up to h_max = sqrt(outline area) / divisions.

Meshes are symmetric where the mechanism is about x = 0: a body that is its own mirror
image is meshed on its right half and reflected; a body left of x = 0 is meshed as its
mirror image and reflected. So the halves of a symmetric mechanism get mirror-image meshes,
and its jaws move as mirror images to round-off.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .stubs import stub

__all__ = ["cut_faces", "mesh_body"]

_MIRROR = np.array([-1.0, 1.0])
#: elements across a face at the face (then growing at 0.3 per unit distance): the stub
#: ends there, bending; 6 left the elliptical-pivot variant 0.08 % stiffer than 12 does,
#: and 24 moves it by 0.02 % more
FACE_DIVISIONS = 12.0


def _size_field(body, faces, divisions: float):
    from .geometry import polygon_properties

    area = polygon_properties(body.outline)[0]
    h_max = np.sqrt(area) / divisions
    segs = [(f.a, f.b, f.width) for f in faces if f.role != "clamp"]

    def size(q):
        h = np.full(q.shape[1], h_max)
        for a, b, w in segs:
            d = b - a
            s = np.clip(((q - a[:, None]) * d[:, None]).sum(0) / (d @ d), 0.0, 1.0)
            gap = np.hypot(*(a[:, None] + s * d[:, None] - q))
            h = np.minimum(h, w / FACE_DIVISIONS + 0.3 * gap)
        return h

    return size, h_max


def _canonical(outline) -> np.ndarray:
    """The outline counter-clockwise from its lexicographically least vertex: a body and
    its mirror image then reach the mesher as the same input."""
    o = np.asarray(outline, dtype=float)
    x, y = o[:, 0], o[:, 1]
    if (x * np.roll(y, -1) - np.roll(x, -1) * y).sum() < 0:
        o = o[::-1]
    k = min(range(len(o)), key=lambda i: (o[i, 0], o[i, 1]))
    return np.roll(o, -k, axis=0)


def _key2(q) -> tuple:
    return (float(q[0]) + 0.0, float(q[1]) + 0.0)          # -0.0 and 0.0 alike


def _self_symmetric(body, faces) -> bool:
    """The body is its own mirror image about x = 0: outline and faces."""
    o = {_key2(q) for q in np.asarray(body.outline)}
    if o != {_key2((-q[0], q[1])) for q in o}:
        return False
    segs = {frozenset((_key2(f.a), _key2(f.b))) for f in faces}
    return segs == {frozenset((_key2((-f.a[0], f.a[1])), _key2((-f.b[0], f.b[1]))))
                    for f in faces}


def _right_half(outline):
    """The part x >= 0 of a polygon (Sutherland-Hodgman against one half-plane), or None
    when it is not one simple piece of exactly half the area."""
    from .geometry import polygon_properties

    o = _canonical(outline)
    out = []
    for a, b in zip(o, np.roll(o, -1, axis=0)):
        if a[0] >= 0.0:
            out.append(a)
        if (a[0] < 0.0) != (b[0] < 0.0) and a[0] != 0.0 and b[0] != 0.0:
            out.append(np.array([0.0, a[1] + (b[1] - a[1]) * (0.0 - a[0]) / (b[0] - a[0])]))
    half = [q for i, q in enumerate(out) if not np.array_equal(q, out[i - 1])]
    if len(half) < 3:
        return None
    h = np.array(half)
    on_axis = np.flatnonzero(h[:, 0] == 0.0)
    if on_axis.size != 2 or abs(polygon_properties(h)[0] * 2.0 / polygon_properties(o)[0]
                                - 1.0) > 1e-12:
        return None
    return h


def _mirror_mesh(p, t):
    """A half mesh and its mirror image about x = 0, joined at their nodes on x = 0."""
    n = p.shape[1]
    on_axis = p[0] == 0.0
    mirror = np.where(on_axis, np.arange(n), n + np.cumsum(~on_axis) - 1)   # node's image
    P = np.hstack([p, p[:, ~on_axis] * _MIRROR[:, None]])
    return P, np.hstack([t, mirror[t[[0, 2, 1]]]])


def _stubbed(spec, body, faces):
    """(face, hinge, its end on this body) of each hinge end face that carries a stub."""
    from . import stubs

    for f in faces:
        if f.role == "hinge":
            h = next(h for h in spec.hinges if h.name == f.name)
            k = h.bodies.index(body.name)
            if stubs.cuts(h.profile)[k] > 0.0:
                yield f, h, k


def cut_faces(spec, body, faces) -> list:
    """The body's faces with each hinge's end face replaced by its stub's cut face."""
    from .stubs import cut_face

    cut = {id(f): cut_face(h, k) for f, h, k in _stubbed(spec, body, faces)}
    return [cut.get(id(f), f) for f in faces]


def _stubs(spec, body, faces, size) -> list:
    """The stub polygons of the hinges ending on ``body`` (``faces``: its edge faces)."""
    return [stub(h, k, size, f) for f, h, k in _stubbed(spec, body, faces)]


def _half_pieces(pieces):
    """The pieces' parts at x >= 0, or None when a piece other than the first crosses x = 0
    (or the first's half is not one simple piece)."""
    half = _right_half(pieces[0])
    if half is None:
        return None
    out = [half]
    for p in pieces[1:]:
        lo, hi = float(p[:, 0].min()), float(p[:, 0].max())
        if lo < 0.0 < hi:
            return None
        if lo >= 0.0:
            out.append(p)
    return out


def mesh_body(spec, body, faces, points, divisions: float):
    """(p, t, h_max, faces at the cuts) of a body of a validated mechanism; ``faces``: its
    faces of faces.py, ``points``: extra vertices (outputs)."""
    from ..fem2d import mesher

    cut = cut_faces(spec, body, faces)
    size, h_max = _size_field(body, cut, divisions)
    pieces = [np.asarray(body.outline, float)] + _stubs(spec, body, faces, size)
    extra = [f.a for f in cut] + [f.b for f in cut] + [np.asarray(q, float) for q in points]
    half = _half_pieces(pieces) if _self_symmetric(body, cut) else None
    flip = half is None and float(np.asarray(body.outline)[:, 0].mean()) < 0.0
    m = _MIRROR if flip else np.ones(2)
    if half is not None:
        pieces, extra = half, [(abs(q[0]), q[1]) for q in extra]
    mirrored = replace(body, outline=np.asarray(body.outline) * m)
    msize, _ = _size_field(mirrored, [replace(f, a=f.a * m, b=f.b * m) for f in cut],
                           divisions)
    pieces = sorted((_canonical(p * m) for p in pieces), key=lambda p: _key2(p[0]))
    extra = sorted({_key2(np.asarray(q) * m) for q in extra})
    p, t = mesher.mesh_domain(pieces, msize, points=np.array(extra))
    if half is not None:
        p, t = _mirror_mesh(p, t)
    elif flip:
        p, t = p * m[:, None], t[[0, 2, 1]]
    return p, t, h_max, cut
