"""The mechanism's material as one plate: the pieces, the size field and the regions.

The whole device is one piece of metal: every body's outline and every hinge's profile,
fused along the hinge end faces. This module describes that plate for
:func:`flexgripper.fem2d.mesher.mesh_domain`, with no idealisation at the hinge ends:

- each body is its outline polygon;
- each hinge is its profile laid out in the global frame: axial x from ``hinge.start`` along
  ``hinge.direction``, the material within +-t(x)/2 along the normal (-dy, dx). Its two end
  segments are exactly the hinge faces of :mod:`flexgripper.mechanism.faces` (the snapped
  end points a/b, bit for bit), so the hinge polygon shares them with its bodies' edges. The
  curved notch is polygonised with a vertex spacing that follows the local element size and
  keeps the chord sag below ``SAG`` of the local thickness (a straight-sided mesh of a curve
  that close changes a compliance ~ t^3 by a few 1e-4 at most).

The size field h(q) [m] is the smallest of cones h_i + GRADING * distance: in a hinge
h = t(x)/(2 level), limited along the axis to the same slope; in a body h_body / level, with
h_body the smaller of sqrt(area)/20 and a third of the body's thinnest part. So level 1, 2,
4, 8 ... halves every element near the hinges and in the bodies, and the mesh grades away
from the necks. At a notch surface h is also at most the chord of sag SAG (growing away
from the surface at the same slope): the notch's vertices are mesh vertices, and vertices
closer than the elements beside them would make slivers. Where that chord is the smaller
(near the necks of the coarse levels) the surface's elements do not halve with the level.

``Regions`` tells which hinge or body a point (a triangle's centroid) is in, for the peak
stress of each part.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..mechanism.faces import body_faces
from ..mechanism.geometry import polygon_properties

__all__ = ["pieces", "SizeField", "Regions", "hinge_polygon", "hinge_end_faces", "notch_x",
           "inside_polygon", "polygon_distance", "GRADING", "SAG"]

#: slope of the size field away from a hinge or a body [m/m]
GRADING = 0.3
#: largest chord sag of the polygonised notch, relative to the local thickness
SAG = 1e-4
#: elements across a body's thinnest part, and across sqrt(area), at level 1
_ACROSS_THINNEST, _ACROSS_AREA = 3.0, 20.0
_FINE = 4001            # fine samples of each smooth piece of a notch surface


def hinge_end_faces(spec, hinge):
    """The hinge's two end faces (start on bodies[0], end on bodies[1]) from faces.py."""
    out = []
    for k in (0, 1):
        body = spec.body(hinge.bodies[k])
        out.append(next(f for f in body_faces(spec, body)
                        if f.role == "hinge" and f.name == hinge.name))
    return out


def _thinnest(outline) -> float:
    """The body's thinnest part [m]: the least distance between two edges that face each
    other across material (inward normals opposed and pointing at one another)."""
    a = np.asarray(outline, float)
    b = np.roll(a, -1, axis=0)
    sign = 1.0 if _signed_area(a) > 0 else -1.0   # inward normal: d turned left if CCW
    d = b - a
    n = sign * np.stack([-d[:, 1], d[:, 0]], axis=1) / np.hypot(d[:, 0], d[:, 1])[:, None]
    c = 0.5 * (a + b)
    k = len(a)
    best = math.inf
    for i in range(k):
        for j in range(i + 2, k):
            if (i == 0 and j == k - 1) or n[i] @ n[j] > -0.3:
                continue
            if (c[j] - c[i]) @ n[i] <= 0 or (c[i] - c[j]) @ n[j] <= 0:
                continue
            best = min(best, _segment_gap(a[i], b[i], a[j], b[j]))
    return best


def _signed_area(a) -> float:
    x, y = a[:, 0], a[:, 1]
    return 0.5 * float((x * np.roll(y, -1) - np.roll(x, -1) * y).sum())


def _segment_gap(a, b, c, d) -> float:
    """Least distance between segments a-b and c-d (not crossing)."""
    return min(_point_segment(a, c, d), _point_segment(b, c, d), _point_segment(c, a, b),
               _point_segment(d, a, b))


def _point_segment(p, a, b) -> float:
    e = b - a
    s = min(max(float((p - a) @ e) / float(e @ e), 0.0), 1.0)
    return float(np.hypot(*(a + s * e - p)))


def inside_polygon(q, poly) -> np.ndarray:
    """(n,) bool: the points q (2, n) inside the polygon (even-odd rule)."""
    x, y = q
    a = np.asarray(poly, float)
    b = np.roll(a, -1, axis=0)
    inside = np.zeros(x.shape, dtype=bool)
    for (x0, y0), (x1, y1) in zip(a, b):
        cross = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= cross & (x < xc)
    return inside


def polygon_distance(q, poly) -> np.ndarray:
    """(n,) distance from q (2, n) to the polygon's edges."""
    a = np.asarray(poly, float)
    b = np.roll(a, -1, axis=0)
    out = np.full(q.shape[1], np.inf)
    for p0, p1 in zip(a, b):
        e = p1 - p0
        s = np.clip(((q[0] - p0[0]) * e[0] + (q[1] - p0[1]) * e[1]) / float(e @ e), 0.0, 1.0)
        out = np.minimum(out, np.hypot(p0[0] + s * e[0] - q[0], p0[1] + s * e[1] - q[1]))
    return out


@dataclass(frozen=True)
class _HingeCone:
    """One hinge's part of the size field: h(x) along its axis (t(x)/(2 level)) and the
    chord of SAG at its surfaces, each Lipschitz-limited along x, in the hinge's frame."""

    start: np.ndarray
    d: np.ndarray
    n: np.ndarray
    length: float
    xs: np.ndarray
    t: np.ndarray
    h: np.ndarray
    chord: np.ndarray

    def __call__(self, q, grading: float) -> np.ndarray:
        r = q - self.start[:, None]
        s, y = self.d @ r, np.abs(self.n @ r)
        sc = np.clip(s, 0.0, self.length)
        half = 0.5 * np.interp(sc, self.xs, self.t)
        axial = np.maximum(np.maximum(-s, s - self.length), 0.0)
        body = np.interp(sc, self.xs, self.h) + grading * np.hypot(
            axial, np.maximum(y - half, 0.0))
        surface = np.interp(sc, self.xs, self.chord) + grading * np.hypot(axial, y - half)
        return np.minimum(body, surface)


def _limited(xs, h, grading):
    """h(x) made grading-Lipschitz: min_j h_j + grading |x - x_j| (two sweeps)."""
    h = h.copy()
    dx = np.diff(xs)
    for i in range(1, h.size):
        h[i] = min(h[i], h[i - 1] + grading * dx[i - 1])
    for i in range(h.size - 2, -1, -1):
        h[i] = min(h[i], h[i + 1] + grading * dx[i])
    return h


class SizeField:
    """Target element size h(q) [m] of the whole plate at one level (see the module)."""

    def __init__(self, spec, level: float, grading: float = GRADING):
        self.level, self.grading = float(level), float(grading)
        self.cones = [self._cone(h) for h in spec.hinges]
        self.bodies = []
        for b in spec.bodies:
            area = polygon_properties(b.outline)[0]
            hb = min(math.sqrt(area) / _ACROSS_AREA, _thinnest(b.outline) / _ACROSS_THINNEST)
            self.bodies.append((np.asarray(b.outline, float), hb / self.level))

    def _cone(self, hinge) -> _HingeCone:
        prof = hinge.profile
        L = prof.length
        cuts = [0.0] + sorted(b for b in prof.breakpoints if 0.0 < b < L) + [L]
        xs, ts, chord = [], [], []
        for k, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
            x, t, _, kappa = _surface(prof, a, b)
            with np.errstate(divide="ignore"):
                c = np.sqrt(8.0 * SAG * t / kappa)
            sl = slice(0 if k == 0 else 1, None)
            xs.append(x[sl]), ts.append(t[sl]), chord.append(c[sl])
        xs, ts, chord = np.concatenate(xs), np.concatenate(ts), np.concatenate(chord)
        d = np.asarray(hinge.direction, float)
        return _HingeCone(np.asarray(hinge.start, float), d, np.array([-d[1], d[0]]), L, xs,
                          ts, _limited(xs, ts / (2.0 * self.level), self.grading),
                          _limited(xs, np.minimum(chord, L), self.grading))

    def __call__(self, q) -> np.ndarray:
        q = np.asarray(q, float)
        h = np.full(q.shape[1], np.inf)
        for cone in self.cones:
            h = np.minimum(h, cone(q, self.grading))
        for poly, hb in self.bodies:
            gap = np.where(inside_polygon(q, poly), 0.0, polygon_distance(q, poly))
            h = np.minimum(h, hb + self.grading * gap)
        return h


def _surface(profile, a: float, b: float):
    """Fine samples of one smooth piece [a, b] of the notch surface y = t(x)/2 (local
    frame): x, t, arc length and curvature, clustered at both ends (where a notch that meets
    its body tangentially turns fastest)."""
    u = np.linspace(0.0, 1.0, _FINE)
    x = a + (b - a) * 0.5 * (1.0 - np.cos(np.pi * u))
    x[0], x[-1] = a, b
    t = np.asarray(profile.t(x), float)
    dx, dy = np.diff(x), np.diff(0.5 * t)
    ds = np.hypot(dx, dy)
    s = np.concatenate(([0.0], np.cumsum(ds)))
    phi = np.unwrap(np.arctan2(dy, dx))
    kappa = np.zeros(x.size)
    kappa[1:-1] = np.abs(np.diff(phi)) / (0.5 * (ds[1:] + ds[:-1]))
    kappa[0], kappa[-1] = kappa[1], kappa[-2]
    return x, t, s, kappa


def notch_x(hinge, size, x0: float = 0.0, x1: float | None = None,
            sag: float = SAG) -> np.ndarray:
    """The x of the polygon's vertices along the hinge between x0 and x1 (both sides share
    them): spacing the local element size, and at most the chord whose sag is ``sag`` t."""
    prof = hinge.profile
    L = prof.length
    x1 = L if x1 is None else float(x1)
    d = np.asarray(hinge.direction, float)
    n = np.array([-d[1], d[0]])
    cuts = [x0] + sorted(b for b in prof.breakpoints if x0 < b < x1) + [x1]
    out = [x0]
    for a, b in zip(cuts[:-1], cuts[1:]):
        x, t, s, kappa = _surface(prof, a, b)
        axis = hinge.start[:, None] + d[:, None] * x
        h = np.minimum(size(axis + n[:, None] * 0.5 * t), size(axis - n[:, None] * 0.5 * t))
        with np.errstate(divide="ignore"):
            chord = np.sqrt(8.0 * sag * t / kappa)
        rho = 1.0 / np.minimum(h, chord)
        cum = np.concatenate(([0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(s))))
        m = max(1, int(math.ceil(cum[-1] - 1e-9)))
        xs = np.interp(np.linspace(0.0, cum[-1], m + 1)[1:-1], cum, x)
        out.extend(xs)
        out.append(b)
    return np.array(out)


def hinge_polygon(hinge, faces, size) -> np.ndarray:
    """(k, 2) polygon of one hinge in the global frame, counter-clockwise: the -n side from
    the start face to the end face, then the +n side back. Its four corners are the faces'
    end points exactly (``faces``: the start and the end face, from ``hinge_end_faces``)."""
    d = np.asarray(hinge.direction, float)
    n = np.array([-d[1], d[0]])
    x = notch_x(hinge, size)
    half = 0.5 * np.asarray(hinge.profile.t(x), float)
    axis = hinge.start[None, :] + x[:, None] * d[None, :]
    low, high = axis - half[:, None] * n, axis + half[:, None] * n
    for row, face, centre in ((0, faces[0], hinge.start), (-1, faces[1], hinge.end)):
        a, b = (face.a, face.b) if (face.a - centre) @ n < 0 else (face.b, face.a)
        low[row], high[row] = a, b
    return np.vstack([low, high[::-1]])


class Regions:
    """Which part a point is in: ``names`` (the hinges, then the bodies), ``kinds`` ('hinge'
    or 'body'); calling it on (2, n) points gives (n,) indices into ``names`` (-1: none).
    A hinge is its polygon exactly (the side vertices as functions of x along its axis)."""

    def __init__(self, spec, hinge_polys):
        self.names = tuple(h.name for h in spec.hinges) + tuple(b.name for b in spec.bodies)
        self.kinds = ("hinge",) * len(spec.hinges) + ("body",) * len(spec.bodies)
        self._hinges = []
        for h, poly in zip(spec.hinges, hinge_polys):
            d = np.asarray(h.direction, float)
            n = np.array([-d[1], d[0]])
            r = poly - np.asarray(h.start, float)
            s, y = r @ d, r @ n
            k = poly.shape[0] // 2
            self._hinges.append((np.asarray(h.start, float), d, n, h.profile.length,
                                 s[:k], y[:k], s[k:][::-1], y[k:][::-1]))
        self._bodies = [np.asarray(b.outline, float) for b in spec.bodies]

    def __call__(self, q) -> np.ndarray:
        q = np.asarray(q, float)
        out = np.full(q.shape[1], -1)
        for i, (start, d, n, L, s_lo, y_lo, s_hi, y_hi) in enumerate(self._hinges):
            r = q - start[:, None]
            s, y = d @ r, n @ r
            inside = ((s >= 0.0) & (s <= L) & (y >= np.interp(s, s_lo, y_lo))
                      & (y <= np.interp(s, s_hi, y_hi)))
            out[(out < 0) & inside] = i
        for j, poly in enumerate(self._bodies):
            out[(out < 0) & inside_polygon(q, poly)] = len(self._hinges) + j
        return out


def _extra_points(spec, polys) -> np.ndarray:
    """(m, 2) points the mesh must have as vertices that are not piece vertices already: the
    ends of the actuator, reaction and clamp faces, the actuator points, the outputs."""
    cand = []
    for b in spec.bodies:
        for f in body_faces(spec, b):
            if f.role != "hinge":
                cand += [f.a, f.b]
    cand += [a.point for a in spec.actuators] + [o.point for o in spec.outputs]
    verts = np.vstack(polys)
    scale = 1e-12 * float(np.ptp(verts, axis=0).max())
    out = []
    for c in cand:
        c = np.asarray(c, float)
        if np.hypot(*(verts - c).T).min() > scale and all(
                np.hypot(*(c - o)) > scale for o in out):
            out.append(c)
    return np.array(out).reshape(-1, 2)


def pieces(spec, level: float):
    """The plate of a validated mechanism at refinement ``level`` (1, 2, 4, ...): (polygons
    [the bodies' outlines, then the hinges'], size field, extra vertices (m, 2), Regions)."""
    size = SizeField(spec, level)
    hinge_polys = [hinge_polygon(h, hinge_end_faces(spec, h), size) for h in spec.hinges]
    polys = [np.asarray(b.outline, float) for b in spec.bodies] + hinge_polys
    return polys, size, _extra_points(spec, polys), Regions(spec, hinge_polys)
