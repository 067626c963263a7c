"""Point C as the device publishes it: ``point_c`` is a geometry_msgs/PoseStamped of the
output point in the base frame, its position [m] and its rotation about z (a quaternion).

One place for reading a coordinate off such a pose (x, y [m], or theta [rad] from the
quaternion), for the output points' rest positions in the mechanism file, and for the
controlled axis as a displacement from rest: the controller, the runner's log, the
identification from recordings and the replay analysis all read point C through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["axis_value", "pose_axis", "reading_axis", "rest_point", "sample_axis",
           "ControlledAxis"]


def axis_value(x: float, y: float, qz: float, qw: float, axis: int) -> float:
    """The coordinate ``axis`` (0 x, 1 y [m], 2 theta [rad]) of a planar pose given by its
    position and the z and w parts of its quaternion."""
    if axis == 2:
        return 2.0 * math.atan2(qz, qw)
    return float(x if axis == 0 else y)


def sample_axis(rest_xy, values, n_joints: int, axis: int) -> float:
    """:func:`axis_value` of point C's pose in a sample's ``values`` (sample_map's order,
    about ``rest_xy``; see flexgripper.nodes.samples.point_pose), with the same arithmetic
    and no pose made: the in-process run's feedback, a sample at a time."""
    return reading_axis(rest_xy, values[3 * n_joints + axis], axis)   # (the same sums)


def reading_axis(rest_xy, d: float, axis: int) -> float:
    """:func:`axis_value` of point_c_measured's pose for the sensor's reading ``d`` (the
    rest pose of point C, d added along the axis: Measurements.pose), with the same
    arithmetic and no pose made: the in-process run's measured feedback."""
    if axis == 2:
        half = 0.5 * d
        return 2.0 * math.atan2(math.sin(half), math.cos(half))
    return float(rest_xy[axis] + d)


def pose_axis(pose, axis: int) -> float:
    """:func:`axis_value` of a Pose (ours, rclpy's or a decoder's)."""
    p, q = pose.position, pose.orientation
    return axis_value(p.x, p.y, float(q.z), float(q.w), axis)


def rest_point(spec, name: str):
    """The rest position (x, y) [m] of the output point ``name`` of a mechanism spec."""
    for o in spec.outputs:
        if o.name == name:
            return o.point
    raise KeyError(f"the mechanism has no output point {name!r}")


@dataclass(frozen=True)
class ControlledAxis:
    """The mechanism's controlled output: its point, axis (0 x, 1 y, 2 theta) and rest
    value along that axis (0 for theta)."""

    name: str
    axis: int
    rest: float

    @classmethod
    def of(cls, spec) -> "ControlledAxis":
        name, axis = spec.controlled_output
        rest = 0.0 if axis == 2 else float(rest_point(spec, name)[axis])
        return cls(name, axis, rest)

    def displacement(self, pose) -> float:
        """The controlled output of a point_c pose: its displacement from rest [m or rad]."""
        return pose_axis(pose, self.axis) - self.rest
