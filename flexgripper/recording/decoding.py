"""Plain values of the messages the replay reads at the device rate, decoded through the
layouts learnt from the library (:mod:`flexgripper.recording.layout`), not by hand.

Why: the general decoder (mcap-ros2-support, pure Python) costs 15-30 us per message, and
an hour at 1 kHz of point_c, force_command and joint_states is 10.8 million messages. The
first message of each shape is decoded by the rosbags Jazzy typestore and taken only if the
typestore encodes it back to the same bytes (so a different definition of the type is never
read as ours); its layout is learnt, and the next messages of that shape are read by one
``struct`` at the learnt offsets (under 1 us). Anything else -- a byte order or padding
the layout does not match, a fifth shape on a topic, bytes the typestore does not give back
-- raises :class:`NotFastCDR`, and the reader decodes it with the bag's own schema.
"""

from __future__ import annotations

from typing import NamedTuple

from .. import msgs
from .layout import Layout

__all__ = ["NotFastCDR", "Pose", "fast_decoders", "LearntDecoder", "as_pose", "command_values"]


class NotFastCDR(ValueError):
    """Not a message these decoders read (the reader's general decoder takes it)."""


class Pose(NamedTuple):
    """geometry_msgs/PoseStamped as plain values: stamp [ns], frame, position [m], quaternion."""

    stamp_ns: int
    frame_id: str
    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float


def _pose(layout: Layout, v: tuple) -> Pose:
    return Pose(v[0] * 1_000_000_000 + v[1], layout.message.header.frame_id, *v[2:9])


def as_pose(msg) -> Pose:
    """A PoseStamped as plain values, whichever decoder read it."""
    if isinstance(msg, Pose):
        return msg
    st, q, o = msg.header.stamp, msg.pose.position, msg.pose.orientation
    return Pose(int(st.sec) * 1_000_000_000 + int(st.nanosec), str(msg.header.frame_id),
                float(q.x), float(q.y), float(q.z), float(o.x), float(o.y), float(o.z),
                float(o.w))


def command_values(msg) -> tuple:
    """(values, names, stamp [ns] or None) of a command, whichever decoder read it: a
    Float64MultiArray's data (no names, no stamp), or a JointState's effort, names and
    stamp (a fast decoded JointState is (stamp, names, position, velocity, effort));
    values None for any other message (a fast decoded pose too)."""
    if isinstance(msg, Pose):
        return None, (), None
    if isinstance(msg, tuple):
        if len(msg) == 5 and isinstance(msg[1], tuple):
            return msg[4], msg[1], msg[0]
        return msg, (), None
    data = getattr(msg, "data", None)
    if data is not None:
        return tuple(data), (), None
    effort = getattr(msg, "effort", None)
    if effort is None:
        return None, (), None
    st = msg.header.stamp
    return (tuple(effort), tuple(getattr(msg, "name", ())),
            int(st.sec) * 1_000_000_000 + int(st.nanosec))


def _joint_state(layout: Layout, v: tuple) -> tuple:
    """(stamp [ns], names, position, velocity, effort)."""
    m = layout.message
    a = 2 + len(m.position)
    b = a + len(m.velocity)
    return (v[0] * 1_000_000_000 + v[1], tuple(m.name), v[2:a], v[a:b], v[b:])


def _data(layout: Layout, v: tuple) -> tuple:
    n = len(layout.message.data)
    return v[len(v) - n:] if n else ()


PLAIN = {"geometry_msgs/msg/PoseStamped": _pose, "sensor_msgs/msg/JointState": _joint_state,
         "std_msgs/msg/Float64MultiArray": _data,
         "std_msgs/msg/Float64": lambda layout, v: v[0]}


class LearntDecoder:
    """CDR bytes of one type -> its plain values, through up to ``shapes`` learnt layouts."""

    def __init__(self, type_name: str, plain, shapes: int = 4):
        self.type_name, self.plain, self.shapes = type_name, plain, shapes
        self.cls = msgs.message_class(type_name)
        self.layouts: list[Layout] = []

    def __call__(self, data):
        for layout in self.layouts:
            v = layout.decode(data)
            if v is not None:
                return self.plain(layout, v)
        msg = self._library(data)
        layout = next((x for x in self.layouts if x.fits(msg)), None)
        if layout is None and len(self.layouts) < self.shapes:
            layout = Layout.learn(msg)
            if layout is not None:
                self.layouts.append(layout)
        if layout is None:
            raise NotFastCDR(f"no layout for this {self.type_name}")
        return self.plain(layout, layout.values(msg))

    def _library(self, data):
        """The message by the typestore, if the typestore gives the same bytes back."""
        ts = msgs.typestore()
        try:
            raw = ts.deserialize_cdr(bytes(data), self.type_name)
            same = bytes(ts.serialize_cdr(raw, self.type_name,
                                          little_endian=bytes(data[1:2]) == b"\x01")) == data
        except Exception as exc:  # noqa: BLE001 -- any failure: the general decoder's turn
            raise NotFastCDR(f"the typestore cannot read it: {exc}") from None
        if not same:
            raise NotFastCDR("another layout of the type (the bytes do not come back)")
        return msgs.from_decoded(self.cls, raw)


def fast_decoders() -> dict:
    """ROS type -> a fresh decoder (layouts are learnt per recording)."""
    return {t: LearntDecoder(t, plain) for t, plain in PLAIN.items()}
