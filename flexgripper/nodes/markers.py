"""visualization_msgs/MarkerArray of the deformed mechanism (the device's ``markers``).

Bodies and hinges as closed line strips, point C as a sphere, displacements exaggerated by
``exaggeration``; positions in the mechanism's frame [m].

:class:`MarkerTemplate` gives the message as CDR bytes: the array is built and encoded
once, and each update writes the new coordinates and stamps into a copy of those bytes at
their offsets, with numpy. Written here because building the ~450 Point messages of one
array costs about 1.5 ms in Python, more than a 1 kHz device has between two samples; an
update this way costs tens of microseconds, and rclpy publishes the bytes as they are.
"""

from __future__ import annotations

import struct

import numpy as np

from .. import msgs as _ours
from ..mechanism.draw import elastic_outline_map, hinge_outline
from ..mechanism.geometry import rotation
from ..msgs import time_from_ns
from .pose import rest_point

__all__ = ["marker_array", "MarkerTemplate", "marker_geometry"]

_BODY, _GROUND, _HINGE, _POINT = (0.2, 0.45, 0.75), (0.6, 0.6, 0.6), (0.9, 0.4, 0.1), \
    (0.5, 0.1, 0.6)


def marker_geometry(model, point_name: str, hinge_points: int = 24):
    """The linear picture of the mechanism: point i of the array is
    ``base[i] + d_i + R(theta_i) off[i]`` with (d_x, d_y, theta)_i = ``G[3i:3i+3] @ u``
    for displacements ``u`` (ndof): rigid bodies move rigidly with their dofs (the
    exaggerated rotation applied exactly, so the picture stays undistorted), an elastic
    body's outline follows its FEM field (``draw.elastic_outline_map``), a hinge's outline
    follows its nodes, interpolated along its axis; the last point is the output point.
    Returns (base (P, 2), off (P, 2), G (3P, ndof), rings: [(ns, grounded, n_points)])."""
    base, off, rows, rings = [], [], [], []
    grounded = {b.name: b.grounded for b in model.spec.bodies}
    for b in model.spec.bodies:
        if b.name in model.elastic:                # the outline follows the body's field
            pts, R = elastic_outline_map(model, b)
            ring = np.vstack([pts, pts[:1]])
            base.append(ring)
            off.append(np.zeros_like(ring))
            rows.append(np.concatenate([R, np.zeros((len(pts), 1, model.ndof))],
                                       axis=1)[np.r_[np.arange(len(pts)), 0]]
                        .reshape(-1, model.ndof))
            rings.append(("bodies", grounded[b.name], len(ring)))
            continue
        ring = np.vstack([b.outline, b.outline[:1]])
        base.append(np.repeat(np.asarray(b.centroid, float)[None, :], len(ring), 0))
        off.append(ring - b.centroid)
        D = model.body_dofs[b.name]
        rows.append(np.tile(D, (len(ring), 1)))
        rings.append(("bodies", grounded[b.name], len(ring)))
    for h in model.hinges:
        R = rotation(h.direction)[:2, :2]
        xb = h.segments.x_bounds
        pts = hinge_outline(h, hinge_points)
        pts = np.vstack([pts, pts[:1]])
        x = ((pts - h.start) @ R.T)[:, 0]
        W = np.stack([np.interp(x, xb, e) for e in np.eye(len(xb))], axis=1)   # (P, nodes)
        N = np.stack(h.node_dofs)                                              # (nodes, 3, n)
        axis_pt = h.start + np.outer(x, h.direction)
        base.append(axis_pt)
        off.append(pts - axis_pt)
        rows.append(np.einsum("pk,kan->pan", W, N).reshape(-1, N.shape[2]))
        rings.append(("hinges", False, len(pts)))
    rest = rest_point(model.spec, point_name)
    base.append(np.asarray(rest[:2], float)[None, :])
    off.append(np.zeros((1, 2)))
    P = np.zeros((3, model.ndof))
    P[:2] = model.outputs[point_name][:2]
    rows.append(P)
    return np.vstack(base), np.vstack(off), np.vstack(rows), rings


def marker_array(msgs, rings, points, stamp_ns: int, frame: str):
    """The MarkerArray: ``points`` (P, 2) laid out as ``rings`` (see marker_geometry),
    the last one the output point's sphere."""
    items, start = [], 0
    for ns, grounded, n in rings:
        rgb = _HINGE if ns == "hinges" else (_GROUND if grounded else _BODY)
        items.append(_strip(msgs, stamp_ns, frame, ns, len(items), points[start:start + n],
                            rgb))
        start += n
    sph = _marker(msgs, stamp_ns, frame, "point_c", 0, msgs.Marker.SPHERE, _POINT)
    sph.pose.position.x, sph.pose.position.y = float(points[-1, 0]), float(points[-1, 1])
    sph.scale.x = sph.scale.y = sph.scale.z = 0.15e-3
    items.append(sph)
    arr = msgs.MarkerArray()
    arr.markers = items
    return arr


def _marker(msgs, stamp_ns, frame, ns, ident, kind, rgb):
    mk = msgs.Marker()
    time_from_ns(stamp_ns, out=mk.header.stamp)
    mk.header.frame_id = frame
    mk.ns, mk.id, mk.type, mk.action = ns, ident, kind, msgs.Marker.ADD
    mk.pose.orientation.w = 1.0
    mk.color.r, mk.color.g, mk.color.b, mk.color.a = rgb[0], rgb[1], rgb[2], 1.0
    return mk


def _strip(msgs, stamp_ns, frame, ns, ident, pts, rgb):
    mk = _marker(msgs, stamp_ns, frame, ns, ident, msgs.Marker.LINE_STRIP, rgb)
    mk.scale.x = 0.02e-3                     # line width [m]
    points = []
    for x, y in pts:
        p = msgs.Point()
        p.x, p.y = float(x), float(y)
        points.append(p)
    mk.points = points
    return mk


_SEC0, _NSEC0, _COORD0 = 0x7F3A5C00, 999_990_000, 1.0e10


def _offsets(data: bytes, patterns) -> np.ndarray:
    """Where each placeholder (all of one length, 4 or 8 bytes) is in ``data``: one
    vectorised pass per byte alignment, not a search of the whole encoding per placeholder
    (thousands of them: that was 70 ms a device)."""
    size = len(patterns[0])
    kind = np.dtype(f"<u{size}")
    wanted = np.frombuffer(b"".join(patterns), dtype=kind)
    order = np.argsort(wanted)
    where, hits = np.full(len(patterns), -1), np.zeros(len(patterns), dtype=int)
    for a in range(size):
        n = (len(data) - a) // size
        words = np.frombuffer(data, dtype=kind, count=n, offset=a)
        j = np.searchsorted(wanted, words, sorter=order).clip(0, len(wanted) - 1)
        found = np.flatnonzero(wanted[order[j]] == words)
        k = order[j[found]]
        np.add.at(hits, k, 1)
        where[k] = a + size * found
    if not np.all(hits == 1):
        raise AssertionError("marker template: a placeholder is not unique in the CDR")
    return where


class MarkerTemplate:
    """The device's MarkerArray as CDR bytes, updated in place (see the module docstring)."""

    def __init__(self, model, point_name: str, frame: str, hinge_points: int = 24):
        self.base, self.off, self.G, rings = marker_geometry(model, point_name, hinge_points)
        P = len(self.base)
        n_markers = len(rings) + 1
        # placeholders: unique values whose bytes are found once in the encoding
        coords = _COORD0 + np.arange(2 * P, dtype=float).reshape(P, 2)
        arr = marker_array(_ours, rings, coords, 0, frame)
        for j, mk in enumerate(arr.markers):
            mk.header.stamp.sec, mk.header.stamp.nanosec = _SEC0 + j, _NSEC0 + j
        data = _ours.to_cdr(arr)
        if data[:2] != b"\x00\x01":
            raise AssertionError("marker template: expected little-endian CDR")
        self._xy = _offsets(data, [struct.pack("<d", v) for v in coords.ravel()])
        self._sec = _offsets(data, [struct.pack("<i", _SEC0 + j) for j in range(n_markers)])
        self._nsec = _offsets(data, [struct.pack("<I", _NSEC0 + j)
                                     for j in range(n_markers)])
        self._bytes = np.frombuffer(data, dtype=np.uint8).copy()
        self._k8 = np.arange(8)
        self._k4 = np.arange(4)
        # the coordinates as float64 slots of the bytes (CDR aligns a double to 8 bytes
        # after the 4-byte encapsulation header): one assignment instead of 8 bytes each
        self._slots = (self._xy - 4) // 8 if np.all(self._xy % 8 == 4) else None
        self._modal = None                # (engine, G @ [Phi, 0, R]) of the modal product

    def points(self, u, exaggeration: float, gu=None) -> np.ndarray:
        """The picture's points (P, 2) [m] for displacements ``u`` (ndof), or for ``gu``,
        G @ u made already (:meth:`render_state`)."""
        q = (self.G @ u if gu is None else gu).reshape(-1, 3) * exaggeration
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        ox, oy = self.off[:, 0], self.off[:, 1]
        return self.base + q[:, :2] + np.stack([c * ox - s * oy, s * ox + c * oy], axis=1)

    def render_state(self, engine, z, exaggeration: float, stamp_ns: int) -> bytes:
        """:meth:`render` of the displacements Phi q + R f of ``engine``'s simulator state
        z = [q; v; f], as one product with G [Phi, 0, R], made once per engine (the modes
        are a few, the picture's points thousands)."""
        if self._modal is None or self._modal[0] is not engine:
            self.bind(engine)
        return self.render(None, exaggeration, stamp_ns, gu=self._modal[1] @ z)

    def bind(self, engine) -> None:
        """Make :meth:`render_state`'s product for ``engine`` now (a device does before
        its first sample)."""
        Phi = np.ascontiguousarray(engine.Phi)
        self._modal = (engine, np.hstack([self.G @ Phi, np.zeros((len(self.G), Phi.shape[1])),
                                          self.G @ np.ascontiguousarray(engine.residual)]))

    def render(self, u, exaggeration: float, stamp_ns: int, gu=None) -> bytes:
        """The CDR bytes of the MarkerArray for ``u`` (or ``gu``, see :meth:`points`),
        every marker stamped ``stamp_ns``."""
        buf = self._bytes.copy()
        xy = np.ascontiguousarray(self.points(u, exaggeration, gu), dtype="<f8").reshape(-1)
        if self._slots is not None:
            buf[4:4 + 8 * ((buf.size - 4) // 8)].view("<f8")[self._slots] = xy
        else:
            buf[self._xy[:, None] + self._k8] = xy.view(np.uint8).reshape(-1, 8)
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        buf[self._sec[:, None] + self._k4] = np.frombuffer(struct.pack("<i", sec), np.uint8)
        buf[self._nsec[:, None] + self._k4] = np.frombuffer(struct.pack("<I", nsec), np.uint8)
        return buf.tobytes()
