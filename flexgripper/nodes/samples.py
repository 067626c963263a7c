"""What the device's samples hold: the joints' names, and the sample's two messages made
slot by slot in flexgripper.msgs (the in-process run's hot path)."""

from __future__ import annotations

import math
from array import array

import numpy as np

from .. import msgs as M
from ..dynamics import CommandError
from ..mechanism.assembly import Model
from ..mechanism.description import AXES

__all__ = ["JOINT_AXES", "joint_names", "plain_pose_stamped", "plain_state_messages",
           "point_pose", "probe_sample", "sample_map", "sample_rows"]

JOINT_AXES = AXES          # a hinge's joints: its end's deflection along these
_set = object.__setattr__  # a value of the stored type, without flexgripper.msgs' check


def joint_names(model: Model) -> list[str]:
    """``<hinge>_x``, ``<hinge>_y``, ``<hinge>_theta`` for every hinge (SPEC section 4),
    then one joint per actuator (its name: the actuator's point along its direction, as
    ros2_control's topic-based interface reads the joints it commands)."""
    names = [f"{h.name}_{a}" for h in model.hinges for a in JOINT_AXES]
    names += list(model.actuator_names)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise CommandError([f"joint names: {', '.join(dup)} would name two joints (an "
                            f"actuator named like a hinge joint); rename it in the "
                            f"mechanism file"])
    return names


def point_pose(rest_xy, values, n_joints: int) -> tuple:
    """(x, y, qz, qw) of point C's planar pose in a sample's ``values`` (sample_map's order:
    its displacement x, y, theta after the joints' 3 n values), about ``rest_xy``."""
    (x0, y0), (dx, dy, th) = rest_xy, values[3 * n_joints:]
    return x0 + dx, y0 + dy, math.sin(0.5 * th), math.cos(0.5 * th)


def sample_rows(dev, values, stamp, d) -> tuple:
    """The layout values (:class:`flexgripper.recording.layout.Layout`) of joint_states,
    point_c and point_c_measured of a sample of the device node ``dev``: ``values`` in
    sample_map's order, ``stamp`` (sec, nanosec), d the displacement sensor's reading."""
    sec, nanosec = stamp
    n = len(dev.names)
    js = array("d", stamp)
    js.extend(values[:3 * n])
    x, y, qz, qw = point_pose(dev.rest_xy, values, n)
    mx, my, mqz, mqw = dev.measured.pose(d)
    return (js, array("d", (sec, nanosec, x, y, 0.0, 0.0, 0.0, qz, qw)),
            array("d", (sec, nanosec, mx, my, 0.0, 0.0, 0.0, mqz, mqw)))


def probe_sample(dev) -> list:
    """[(topic, message, row)] of one sample of test numbers of the device node ``dev``:
    the messages its own builders make (in its transport's message classes) and the row
    :func:`sample_rows` makes of the same numbers (the strain's: its readings). A transport
    that publishes or records a sample by its numbers checks them against these first."""
    meas = dev.measured
    values = array("d", [1e-7 * (i + 1.5) for i in range(3 * len(dev.names) + 3)])
    strain = [1e-5 * (i + 1.25) for i in range(len(meas.instruments.gauge_names))] or None
    d, stamp = 3.25e-6, (12, 345)
    items = list(zip(("joint_states", "point_c"), dev.state_messages_of(values, *stamp)))
    items += meas.messages_of(d, strain, *stamp)
    rows = list(sample_rows(dev, values, stamp, d)) + ([strain] if strain is not None else [])
    return [(topic, msg, row) for (topic, msg), row in zip(items, rows)]


def _plain_header(msg, frame: str, sec: int, nanosec: int) -> None:
    new = object.__new__
    stamp, header = new(M.Time), new(M.Header)
    _set(stamp, "sec", sec)
    _set(stamp, "nanosec", nanosec)
    _set(header, "stamp", stamp)
    _set(header, "frame_id", frame)
    _set(msg, "header", header)


def plain_pose_stamped(frame: str, x: float, y: float, qz: float, qw: float, sec: int,
                       nanosec: int):
    """A planar PoseStamped in flexgripper.msgs, made slot by slot (see
    :func:`plain_state_messages`)."""
    new = object.__new__
    pc, pose, p, q = new(M.PoseStamped), new(M.Pose), new(M.Point), new(M.Quaternion)
    _plain_header(pc, frame, sec, nanosec)
    _set(p, "x", x)
    _set(p, "y", y)
    _set(p, "z", 0.0)
    _set(q, "x", 0.0)
    _set(q, "y", 0.0)
    _set(q, "z", qz)
    _set(q, "w", qw)
    _set(pose, "position", p)
    _set(pose, "orientation", q)
    _set(pc, "pose", pose)
    return pc


def plain_state_messages(names: list, frame: str, rest_xy, y: array, sec: int,
                         nanosec: int):
    """joint_states and point_c of one sample in flexgripper.msgs, made by object.__new__
    and slot assignments: a third of the constructors' cost, and equal to what they give
    (test_nodes). ``y``: positions, velocities, efforts of the joints, then point C's
    displacement (x, y, theta) from ``rest_xy``."""
    n = len(names)
    js = object.__new__(M.JointState)
    _plain_header(js, frame, sec, nanosec)
    _set(js, "name", names)
    _set(js, "position", y[:n])
    _set(js, "velocity", y[n:2 * n])
    _set(js, "effort", y[2 * n:3 * n])
    return js, plain_pose_stamped(frame, *point_pose(rest_xy, y, n), sec, nanosec)


def sample_map(engine, point: str, columns=None, commands: bool = True) -> np.ndarray:
    """One matrix to what a sample publishes, in order: the joints' positions, velocities
    and efforts (hinge loads, then the actuators' force on the mechanism), then ``point``
    (x, y, theta).

    ``columns``: None maps the engine simulator's state z = [q; v; f] (the actuators' force
    is the state's own); else these output-matrix columns (rows, k) of other loads, the
    contact's (``contact.ContactModel.Y_c``), whose static part adds to the same rows and
    to no force. ``commands`` False: the state's inputs are not the actuators' (the floor's,
    disturbance.response), and add to no effort but a stack's."""
    hinges = [h.name for h in engine.model.hinges]
    rows = engine.output_rows(*[("defl", h) for h in hinges], ("actuator", "pos"),
                              *[("rate", h) for h in hinges], ("actuator", "vel"),
                              *[("load", h) for h in hinges], ("pos", point))
    Y = (engine.output_matrix if columns is None else columns)[rows]
    model = engine.model
    na = len(model.actuator_names)
    # an actuator's effort is its force on the mechanism: the held force, or a stack's
    # k (d e - delta), e the effective voltage held and delta its travel (row nh of Y)
    nh = len(hinges)
    k = model.series_stiffness
    force = -k[:, None] * Y[3 * nh:3 * nh + na]
    if columns is None and commands:              # the state ends with the held command
        force[:, Y.shape[1] - na:] += np.diag(model.gains)
    top = 2 * (3 * nh + na) + 3 * nh
    return np.vstack([Y[:top], force, Y[top:]])
