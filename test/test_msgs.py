"""ROS 2 Jazzy message mirrors: layouts, CDR, definitions and hashes checked against an
independent implementation (rosbags' Jazzy type store), and rclpy's assignment rules."""

import array
import json
from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from flexgripper import msgs as m
from flexgripper.errors import InputError

JAZZY = get_typestore(Stores.ROS2_JAZZY)
ALL_TYPES = sorted(m.MESSAGE_TYPES)

# numpy dtypes rosbags uses for sequences of primitive types
_DTYPES = {"float64": np.float64, "float32": np.float32, "uint8": np.uint8, "int32": np.int32,
           "uint32": np.uint32}


def sample(cls, seed=1):
    """An instance of ``cls`` with a distinct, non-default value in every field (so that two
    swapped fields of one type would give different bytes)."""
    kwargs = {}
    for k, f in enumerate(cls._FIELDS):
        s = (seed * 31 + k) % 997
        if f.prim is None:
            sub = m._REGISTRY[f.base]
            v = [sample(sub, s), sample(sub, s + 7)] if f.seq else sample(sub, s)
        else:
            v = _value(f.base, s)
            if f.seq:
                v = [v, _value(f.base, s + 3)]
        kwargs[f.name] = v
    return cls(**kwargs)


def _value(base, s):
    if base in ("float64", "float32"):
        return 0.25 * s + 0.5          # exact in float32 too
    if base == "int32":
        return -(1000 * s + 1)         # negative: builtin_interfaces sec is int32
    if base in ("uint32", "uint8"):
        return (17 * s) % 251 + 1
    if base == "bool":
        return s % 2 == 1
    if base == "byte":
        return bytes([s % 4])
    if base == "string":
        return f"text-{s}-µ"
    raise AssertionError(base)


def to_rosbags(typename, d):
    """The equivalent rosbags message object, built from our plain dict."""
    kwargs = {}
    for name, desc in JAZZY.fielddefs[typename][1]:
        v = d[name]
        kind, rest = int(desc[0]), desc[1]
        if kind == 2:                           # nested
            v = to_rosbags(rest, v)
        elif kind == 4:                         # sequence
            (ekind, erest), _ = rest
            if int(ekind) == 2:
                v = [to_rosbags(erest, x) for x in v]
            elif erest[0] != "string":
                v = np.array(v, dtype=_DTYPES[erest[0]])
        kwargs[name] = v
    return JAZZY.types[typename](**kwargs)


@pytest.mark.parametrize("typename", ALL_TYPES)
def test_every_type_round_trips_through_cdr(typename):
    cls = m.MESSAGE_TYPES[typename]
    msg = sample(cls)
    data = m.to_cdr(msg)
    assert data[:4] == b"\x00\x01\x00\x00"          # CDR little endian, as ROS 2 publishes
    back = m.from_cdr(cls, data)
    assert back == msg
    assert type(back) is cls
    assert m.to_dict(back) == m.to_dict(msg)


@pytest.mark.parametrize("typename", ALL_TYPES)
def test_cdr_bytes_equal_rosbags_jazzy_serialiser(typename):
    """Same bytes as an independent CDR implementation with Jazzy's layouts, both ways."""
    msg = sample(m.MESSAGE_TYPES[typename], seed=3)
    theirs = bytes(JAZZY.serialize_cdr(to_rosbags(typename, m.to_dict(msg)), typename))
    assert m.to_cdr(msg) == theirs
    assert m.from_cdr(typename, theirs) == msg


@pytest.mark.parametrize("typename", ALL_TYPES)
def test_full_text_parses_to_jazzy_definitions(typename):
    """rosbags parses our concatenated schema into exactly its Jazzy field and constant
    definitions, for the type and every dependency."""
    cls = m.MESSAGE_TYPES[typename]
    parsed = get_types_from_msg(cls.FULL_TEXT, typename)
    assert typename in parsed
    for name, definition in parsed.items():
        assert definition == JAZZY.fielddefs[name], name


def test_full_text_is_rosbag2_concatenation():
    """rosbag2_cpp's order: own text, then each new dependency as written (sorted), depth
    first, after '\\n' + 80 '=' + 'MSG: pkg/Type'."""
    text = m.MarkerArray.FULL_TEXT
    sections = text.split("\n" + "=" * 80 + "\n")
    assert sections[0] == m.MarkerArray.DEFINITION
    names = [s.split("\n", 1)[0] for s in sections[1:]]
    assert names == ["MSG: " + n for n in [
        "visualization_msgs/Marker", "builtin_interfaces/Duration", "geometry_msgs/Point",
        "geometry_msgs/Pose", "geometry_msgs/Quaternion", "geometry_msgs/Vector3",
        "sensor_msgs/CompressedImage", "std_msgs/Header", "builtin_interfaces/Time",
        "std_msgs/ColorRGBA", "visualization_msgs/MeshFile", "visualization_msgs/UVCoordinate"]]
    assert sections[1] == "MSG: visualization_msgs/Marker\n" + m.Marker.DEFINITION
    assert m.Float64.FULL_TEXT == "float64 data\n"          # no dependency: just the text


@pytest.mark.parametrize("typename", ALL_TYPES)
def test_type_hash_matches_rosbags(typename):
    assert m.type_hash(m.MESSAGE_TYPES[typename]) == JAZZY.hash_rihs01(typename)


def test_type_hash_matches_a_jazzy_publisher():
    # `ros2 topic info /joint_states --verbose` on Jazzy (joint_state_broadcaster)
    assert m.type_hash(m.JointState) == \
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"


def test_constants_and_defaults_as_in_rclpy():
    assert m.Quaternion().w == 1.0 and m.Quaternion().x == 0.0
    assert m.DiagnosticStatus.OK == b"\x00" and m.DiagnosticStatus.STALE == b"\x03"
    assert m.DiagnosticStatus().level == b"\x00"
    assert (m.Marker.ARROW_STRIP, m.Marker.MODIFY, m.Marker.DELETEALL) == (12, 0, 3)
    assert m.JointState().position == array.array("d")
    assert m.Marker().mesh_file.data == array.array("B")
    for typename in ALL_TYPES:
        constants = dict((n, v) for n, _, v in JAZZY.fielddefs[typename][0])
        for name, value in constants.items():
            ours = getattr(m.MESSAGE_TYPES[typename], name)
            assert (ours[0] if isinstance(ours, bytes) else ours) == value
    with pytest.raises(TypeError):
        m.Point(1.0, 2.0, 3.0)            # keyword arguments only, as rclpy


def test_node_style_assignment_works_and_stores_like_rclpy():
    msg = m.JointState()
    msg.header.stamp.sec = 3
    msg.header.frame_id = "gripper_base"
    msg.name = ["h1_x", "h1_y"]
    msg.position = [0.1, 0.2]
    msg.velocity = (0.0, 1.0)
    msg.effort = array.array("d", [5.0, 6.0])
    assert isinstance(msg.position, array.array) and msg.position.typecode == "d"
    assert isinstance(msg.velocity, array.array)
    msg.position.append(0.3)              # array.array, as in rclpy
    assert list(msg.position) == [0.1, 0.2, 0.3]
    img = m.CompressedImage(data=b"\x01\x02")
    assert img.data == array.array("B", [1, 2])
    status = m.DiagnosticStatus(level=m.DiagnosticStatus.ERROR)
    assert status.level == b"\x02"
    assert m.from_cdr(m.JointState, m.to_cdr(msg)) == msg


@pytest.mark.parametrize("setter, where", [
    (lambda: setattr(m.Point(), "x", 1), "geometry_msgs/msg/Point.x"),
    (lambda: setattr(m.JointState(), "position", np.zeros(3)), "JointState.position"),
    (lambda: setattr(m.JointState(), "position", [1.0, 2]), "JointState.position[1]"),
    (lambda: setattr(m.JointState(), "name", "abc"), "JointState.name"),
    (lambda: setattr(m.JointState(), "position", array.array("f")), "JointState.position"),
    (lambda: setattr(m.Time(), "nanosec", -1), "builtin_interfaces/msg/Time.nanosec"),
    (lambda: setattr(m.Time(), "sec", 2**31), "builtin_interfaces/msg/Time.sec"),
    (lambda: setattr(m.DiagnosticStatus(), "level", 2), "DiagnosticStatus.level"),
    (lambda: setattr(m.PoseStamped(), "pose", m.Point()), "PoseStamped.pose"),
    (lambda: setattr(m.MarkerArray(), "markers", [m.Marker(), m.Point()]),
     "MarkerArray.markers[1]"),
    (lambda: setattr(m.ColorRGBA(), "r", 1e39), "ColorRGBA.r"),
    (lambda: m.Header(frame_id=3), "std_msgs/msg/Header.frame_id"),
])
def test_bad_assignment_names_the_field(setter, where):
    with pytest.raises(InputError, match=where.replace("[", r"\[").replace("]", r"\]")):
        setter()


def test_unknown_attribute_is_refused():
    with pytest.raises(AttributeError, match="frame_idd"):
        m.Header().frame_idd = "x"


def test_get_fields_and_field_types_as_rclpy():
    assert m.JointState.get_fields_and_field_types() == {
        "header": "std_msgs/Header", "name": "sequence<string>",
        "position": "sequence<double>", "velocity": "sequence<double>",
        "effort": "sequence<double>"}
    types = m.DiagnosticStatus.get_fields_and_field_types()
    assert types["level"] == "octet"
    assert types["values"] == "sequence<diagnostic_msgs/KeyValue>"
    assert m.ColorRGBA.get_fields_and_field_types()["r"] == "float"
    assert m.Marker.get_fields_and_field_types()["frame_locked"] == "boolean"


@pytest.mark.parametrize("typename", ALL_TYPES)
def test_dict_round_trip_is_json(typename):
    msg = sample(m.MESSAGE_TYPES[typename], seed=5)
    d = json.loads(json.dumps(m.to_dict(msg)))
    assert m.from_dict(typename, d) == msg


def test_from_dict_is_lenient_on_numbers_and_strict_on_names():
    msg = m.from_dict(m.PoseStamped, {"header": {"stamp": {"sec": 1}},
                                      "pose": {"position": {"x": 1, "y": 2.5}}})
    assert msg.pose.position.x == 1.0 and isinstance(msg.pose.position.x, float)
    assert msg.pose.orientation.w == 1.0 and msg.header.stamp.sec == 1
    assert m.from_dict("diagnostic_msgs/msg/DiagnosticStatus", {"level": 2}).level == b"\x02"
    with pytest.raises(InputError, match=r"geometry_msgs/msg/Point: unknown field\(s\) q"):
        m.from_dict(m.PoseStamped, {"pose": {"position": {"q": 1.0}}})
    with pytest.raises(InputError, match=r"JointState.position\[1\]"):
        m.from_dict(m.JointState, {"position": [1.0, "a"]})
    with pytest.raises(InputError, match="not a flexgripper message type"):
        m.from_dict("std_msgs/msg/Bool", {})


def test_time_helpers():
    t = m.time_from_ns(1_500_000_001)
    assert (t.sec, t.nanosec) == (1, 500_000_001)
    assert m.to_ns(t) == 1_500_000_001
    rclpy_like = SimpleNamespace(sec=0, nanosec=0)          # e.g. an rclpy msg.header.stamp
    assert m.time_from_ns(np.int64(2_000_000_003), rclpy_like) is rclpy_like
    assert (rclpy_like.sec, rclpy_like.nanosec) == (2, 3)
    header = m.Header()
    m.time_from_ns(7_000_000_000, header.stamp)
    assert header.stamp.sec == 7
    d = m.duration_from_ns(-1)                               # as rclpy's Duration.to_msg
    assert (d.sec, d.nanosec) == (-1, 999_999_999) and m.to_ns(d) == -1
    with pytest.raises(InputError, match="time_ns: must be an integer"):
        m.time_from_ns(1.5)
    with pytest.raises(InputError, match="time_ns: must be >= 0"):
        m.time_from_ns(-5)
    with pytest.raises(InputError, match="int32 seconds range"):
        m.duration_from_ns(2**31 * 10**9)


def test_cdr_errors_are_input_errors():
    msg = m.JointState(name=["a"])
    msg.name.append(3)                    # bypasses the setter, as in rclpy
    with pytest.raises(InputError, match=r"JointState.name\[1\]: must be a str"):
        m.to_cdr(msg)
    with pytest.raises(InputError, match="cannot decode"):
        m.from_cdr(m.JointState, b"\x00\x01\x00\x00\x01")


# --------------------------------------------------------------------------------------------
# The classes as the typestore defines them, and the factory

_KEPT_TEXTS = ("geometry_msgs/msg/Quaternion", "visualization_msgs/msg/Marker",
               "diagnostic_msgs/msg/DiagnosticStatus")


def _rclpy_default(f):
    """What rclpy gives a field of this kind by default (Quaternion.w aside)."""
    if f.seq:
        return array.array(f.prim.typecode) if f.prim and f.prim.typecode else []
    if f.prim is None:
        return m._REGISTRY[f.base]()
    return {bool: False, bytes: b"\x00", int: 0, float: 0.0, str: ""}[f.prim.py]


@pytest.mark.parametrize("typename", ALL_TYPES)
def test_every_class_is_the_typestores_definition(typename):
    cls = m.MESSAGE_TYPES[typename]
    consts, fields = JAZZY.fielddefs[typename]
    assert [f.name for f in cls._FIELDS] == [name for name, _ in fields]
    assert get_types_from_msg(cls.DEFINITION, typename)[typename] == JAZZY.fielddefs[typename]
    for name, _, value in consts:
        ours = getattr(cls, name)
        assert (ours[0] if isinstance(ours, bytes) else ours) == value
    msg = cls()
    for f in cls._FIELDS:
        want = 1.0 if (typename, f.name) == ("geometry_msgs/msg/Quaternion", "w") else \
            _rclpy_default(f)
        got = getattr(msg, f.name)
        assert got == want and type(got) is type(want), f.name


@pytest.mark.parametrize("typename", ALL_TYPES)
def test_definition_is_the_librarys_but_where_kept(typename):
    """The library's text with own-package types named bare; the kept ones differ from it
    only by blank lines and written defaults."""
    package = typename.split("/")[0] + "/"
    theirs = "\n".join(line.removeprefix(package) for line in
                       JAZZY.gendefhash(typename, {}, ros_version=2)[0].split("\n"))
    ours = m.MESSAGE_TYPES[typename].DEFINITION
    if typename in _KEPT_TEXTS:
        assert ours != theirs
        ours = "".join(" ".join(line.split()[:2]) + "\n" for line in ours.splitlines()
                       if line)
    assert ours == theirs


def test_default_values_are_fresh_for_each_message():
    a, b = m.JointState(), m.JointState()
    a.position.append(1.0)
    a.name.append("h1")
    a.header.stamp.sec = 4
    assert (len(b.position), b.name, b.header.stamp.sec) == (0, [], 0)
    assert m.Marker().pose is not m.Marker().pose


def test_constructor_checks_what_it_is_given():
    assert m.Point(x=1.0).x == 1.0 and m.Point(x=1.0).y == 0.0
    assert m.JointState(position=[1.0]).position == array.array("d", [1.0])
    with pytest.raises(InputError, match="geometry_msgs/msg/Point.y"):
        m.Point(x=1.0, y=2)
    with pytest.raises(InputError, match="PoseStamped.header"):
        m.PoseStamped(header=None)
    with pytest.raises(TypeError, match="unexpected keyword argument 'q'"):
        m.Point(q=1.0)


def test_new_fills_defaults_and_checks_every_field():
    header = m.Header(frame_id="gripper_base")
    msg = m.new("geometry_msgs/msg/PoseStamped", header=header)
    assert type(msg) is m.PoseStamped and msg.header is header
    assert msg.pose == m.Pose() and msg.pose.orientation.w == 1.0
    assert m.new("sensor_msgs/JointState", position=[0.5]).position == array.array("d", [0.5])
    assert m.new(m.Float64, data=2.0) == m.Float64(data=2.0)
    assert m.new(m.Quaternion) == m.Quaternion()
    with pytest.raises(InputError, match="geometry_msgs/msg/PoseStamped.pose: must be"):
        m.new(m.PoseStamped, pose=m.Point())
    with pytest.raises(InputError, match=r"JointState.position\[1\]"):
        m.new(m.JointState, position=[1.0, 2])
    with pytest.raises(InputError, match=r"geometry_msgs/msg/Point: unknown field\(s\) q"):
        m.new(m.Point, q=1.0)
    with pytest.raises(InputError, match="not a flexgripper message type"):
        m.new("std_msgs/msg/Bool", data=True)
