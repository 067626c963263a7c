"""visualization_msgs/MarkerArray of the deformed mechanism (the device's ``markers``).

Bodies and hinges as closed line strips, point C as a sphere, displacements exaggerated
by ``exaggeration``; positions in the mechanism's frame [m]. Built with the message classes
of the ``msgs`` namespace given (flexgripper.msgs or the rclpy modules).
"""

from __future__ import annotations

import numpy as np

from ..mechanism.draw import deformed_points
from ..msgs import time_from_ns

__all__ = ["marker_array"]

_BODY, _GROUND, _HINGE, _POINT = (0.2, 0.45, 0.75), (0.6, 0.6, 0.6), (0.9, 0.4, 0.1), \
    (0.5, 0.1, 0.6)


def marker_array(msgs, model, u, point_name: str, point_disp, exaggeration: float,
                 stamp_ns: int, frame: str):
    """The MarkerArray for displacements ``u`` (ndof) and point C's ``point_disp``."""
    bodies, hinges = deformed_points(model, u, exaggeration, hinge_points=24)
    grounded = {b.name: b.grounded for b in model.spec.bodies}
    items = []
    for name, pts in bodies.items():
        items.append(_strip(msgs, stamp_ns, frame, "bodies", len(items), pts,
                            _GROUND if grounded[name] else _BODY))
    for pts in hinges.values():
        items.append(_strip(msgs, stamp_ns, frame, "hinges", len(items), pts, _HINGE))
    rest = next(o.point for o in model.spec.outputs if o.name == point_name)
    sph = _marker(msgs, stamp_ns, frame, "point_c", 0, msgs.Marker.SPHERE, _POINT)
    d = np.asarray(point_disp) * exaggeration
    sph.pose.position.x = float(rest[0] + d[0])
    sph.pose.position.y = float(rest[1] + d[1])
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
    for x, y in np.vstack([pts, pts[:1]]):
        p = msgs.Point()
        p.x, p.y = float(x), float(y)
        points.append(p)
    mk.points = points
    return mk
