"""ROS 2 Jazzy messages as plain Python dataclasses, for running node logic without ROS.

Each class mirrors its Jazzy message field by field (names, order, types, defaults), so code
written as ``msg.header.stamp.sec = 3; msg.data = [0.1, 0.2]`` runs the same on these objects
and on rclpy's. Values are stored the way rclpy stores them: numeric sequences as
``array.array`` (``'d'`` for float64[], ``'f'`` float32[], ``'B'`` uint8[]), string and message
sequences as lists, the ``byte`` type as a 1-byte ``bytes`` (``DiagnosticStatus.OK == b'\\x00'``).
Every assignment is checked as rclpy checks it with ``ROS_PYTHON_CHECK_FIELDS=1`` (a float
field takes a ``float``, not an ``int``; a sequence field takes a list, tuple or ``array.array``,
not a numpy array — use ``.tolist()``), so code that runs here runs on ROS in either mode; a
bad value raises :class:`~flexgripper.errors.InputError` naming ``Type.field``.

Each class carries:

- ``ROS_TYPE``: the ROS 2 type name, e.g. ``"std_msgs/msg/Float64MultiArray"``;
- ``DEFINITION``: its own ``.msg`` field and constant lines;
- ``FULL_TEXT``: the definition with all its dependencies, concatenated the way rosbag2
  stores it as an MCAP ``ros2msg`` schema (rosbag2_cpp ``LocalMessageDefinitionSource``: the
  top-level text, then for each dependency not yet written, in sorted order and depth first,
  a line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's text).

Module functions: :func:`to_cdr` / :func:`from_cdr` (CDR via the rosbags Jazzy typestore),
:func:`to_dict` / :func:`from_dict` (JSON-compatible plain values), :func:`time_from_ns` /
:func:`duration_from_ns` / :func:`to_ns` (builtin_interfaces time), :func:`type_hash`
(REP-2011 RIHS01, what rosbag2 Jazzy records as ``type_description_hash``),
:func:`message_class` and :data:`MESSAGE_TYPES`.

Only the field type/name lines and constants come from the ROS interface definitions
(ros2/common_interfaces and ros2/rcl_interfaces, jazzy); they are the wire interface.
"""

from __future__ import annotations

import array
import hashlib
import json
import math
import operator
from collections import UserList, UserString
from collections.abc import Sequence, Set
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

from .errors import InputError

__all__ = [
    "Time", "Duration", "Header", "Float64", "String", "MultiArrayDimension", "MultiArrayLayout",
    "Float64MultiArray", "ColorRGBA", "Point", "Quaternion", "Pose", "PoseStamped", "Vector3",
    "CompressedImage", "JointState", "UVCoordinate", "MeshFile", "Marker", "MarkerArray",
    "KeyValue", "DiagnosticStatus", "DiagnosticArray", "Clock",
    "MESSAGE_TYPES", "message_class", "to_cdr", "from_cdr", "from_decoded", "to_dict", "from_dict",
    "time_from_ns", "duration_from_ns", "to_ns", "type_hash", "typestore",
]

# --------------------------------------------------------------------------------------------
# .msg primitive types: Python type rclpy stores, array.array typecode of a sequence, IDL name
# (rclpy's get_fields_and_field_types), REP-2011 FieldType id, and the value range rclpy checks.


class _Prim(NamedTuple):
    py: type
    typecode: str | None
    idl: str
    type_id: int
    lo: float | None = None
    hi: float | None = None


_F32_MAX = 3.402823466e+38
_F64_MAX = 1.7976931348623157e+308

_PRIMITIVES = {
    "bool": _Prim(bool, None, "boolean", 15),
    "byte": _Prim(bytes, None, "octet", 16),
    "char": _Prim(int, "B", "uint8", 3, 0, 2**8),        # .msg char is IDL uint8
    "int8": _Prim(int, "b", "int8", 2, -2**7, 2**7),
    "uint8": _Prim(int, "B", "uint8", 3, 0, 2**8),
    "int16": _Prim(int, "h", "int16", 4, -2**15, 2**15),
    "uint16": _Prim(int, "H", "uint16", 5, 0, 2**16),
    "int32": _Prim(int, "i", "int32", 6, -2**31, 2**31),
    "uint32": _Prim(int, "I", "uint32", 7, 0, 2**32),
    "int64": _Prim(int, "q", "int64", 8, -2**63, 2**63),
    "uint64": _Prim(int, "Q", "uint64", 9, 0, 2**64),
    "float32": _Prim(float, "f", "float", 10, -_F32_MAX, _F32_MAX),
    "float64": _Prim(float, "d", "double", 11, -_F64_MAX, _F64_MAX),
    "string": _Prim(str, None, "string", 17),
}
_SEQUENCE_TYPE_ID_OFFSET = 144      # REP-2011: unbounded sequence of T has id T + 144


class _Field(NamedTuple):
    """One field line of a definition: ``base`` is a primitive or ``pkg/Type``."""

    name: str
    base: str
    seq: bool

    @property
    def prim(self) -> _Prim | None:
        return _PRIMITIVES.get(self.base)


def _parse_definition(package: str, text: str) -> tuple[_Field, ...]:
    """Field lines of one of our own definitions (no comments; constants are skipped)."""
    out = []
    for line in text.splitlines():
        words = line.split()
        if not words or "=" in line:
            continue
        typ, name = words[0], words[1]
        seq = typ.endswith("[]")
        base = typ[:-2] if seq else typ
        if base not in _PRIMITIVES and "/" not in base:
            base = f"{package}/{base}"
        out.append(_Field(name, base, seq))
    return tuple(out)


# --------------------------------------------------------------------------------------------
# The message base: rclpy-style checked assignment on slotted, keyword-only dataclasses.

_REGISTRY: dict[str, type] = {}     # "pkg/Type" -> class


def _describe(value) -> str:
    """``float``, ``numpy.ndarray``...: the type of a value, for error messages."""
    t = type(value)
    return t.__name__ if t.__module__ == "builtins" else f"{t.__module__}.{t.__name__}"


class _Message:
    """Base of all message classes: assignments are checked and stored the way rclpy does."""

    __slots__ = ()
    ROS_TYPE = ""
    DEFINITION = ""
    FULL_TEXT = ""
    _FIELDS: tuple[_Field, ...] = ()
    _BY_NAME: dict[str, _Field] = {}
    _PLAIN: dict[str, type] = {}

    def __setattr__(self, name, value):
        # a float into a float64 field, a str into a string field: nothing to check
        if self._PLAIN.get(name) is type(value):
            object.__setattr__(self, name, value)
            return
        spec = self._BY_NAME.get(name)
        if spec is None:
            raise AttributeError(f"{self.ROS_TYPE} has no field {name!r} "
                                 f"(fields: {', '.join(f.name for f in self._FIELDS)})")
        object.__setattr__(self, name, _checked(self.ROS_TYPE, spec, value))

    @classmethod
    def get_fields_and_field_types(cls) -> dict[str, str]:
        """Field names and IDL types, as rclpy's method of that name returns them."""
        out = {}
        for f in cls._FIELDS:
            t = f.prim.idl if f.prim else f.base
            out[f.name] = f"sequence<{t}>" if f.seq else t
        return out


def _fail(where: str, expected: str, value) -> InputError:
    shown = repr(value)
    shown = shown if len(shown) <= 60 else shown[:57] + "..."
    return InputError(f"must be {expected} (as rclpy requires), got {_describe(value)} {shown}",
                      where=where)


def _check_scalar(where: str, prim: _Prim, value):
    if prim.py is bytes:
        if not (isinstance(value, (bytes, bytearray)) and len(value) == 1):
            raise _fail(where, "bytes of length 1, e.g. b'\\x02'", value)
        return bytes(value)
    if prim.py is float:
        if not isinstance(value, float):
            raise _fail(where, "a float", value)
        if (value < prim.lo or value > prim.hi) and not math.isinf(value):
            raise InputError(f"{value!r} is outside the {prim.idl} range", where=where)
        return value
    if prim.py is int:
        if not isinstance(value, int):
            raise _fail(where, "an int", value)
        if not prim.lo <= value < prim.hi:
            raise InputError(f"{value} is outside [{prim.lo}, {prim.hi - 1}]", where=where)
        return value
    if not isinstance(value, prim.py):
        raise _fail(where, f"a {prim.py.__name__}", value)
    return value


def _checked(ros_type: str, spec: _Field, value):
    """The value rclpy would store for ``spec``, or InputError naming ``Type.field``."""
    where = f"{ros_type}.{spec.name}"
    prim = spec.prim
    if not spec.seq:
        if prim is not None:
            return _check_scalar(where, prim, value)
        cls = _REGISTRY[spec.base]
        if not isinstance(value, cls):
            raise _fail(where, f"a {cls.ROS_TYPE} message", value)
        return value
    if prim is not None and prim.typecode and isinstance(value, array.array):
        if value.typecode != prim.typecode:
            raise InputError(f"array.array must have type code {prim.typecode!r}, "
                             f"got {value.typecode!r}", where=where)
        return value
    if not (isinstance(value, (Sequence, Set, UserList))
            and not isinstance(value, (str, UserString))):
        raise _fail(where, "a list, tuple or array.array (numpy arrays: use .tolist())", value)
    if prim is None:
        cls = _REGISTRY[spec.base]
        for i, v in enumerate(value):
            if not isinstance(v, cls):
                raise _fail(f"{where}[{i}]", f"a {cls.ROS_TYPE} message", v)
        return value
    for i, v in enumerate(value):
        _check_scalar(f"{where}[{i}]", prim, v)
    return array.array(prim.typecode, value) if prim.typecode else value


def _message(ros_type: str, definition: str):
    """Class decorator: a keyword-only slotted dataclass carrying its ROS definition."""
    package, _, name = ros_type.split("/")
    specs = _parse_definition(package, definition)

    def wrap(cls):
        cls = dataclass(kw_only=True, slots=True)(cls)
        names = tuple(f.name for f in fields(cls))
        if names != tuple(s.name for s in specs):
            raise AssertionError(f"{ros_type}: dataclass fields {names} do not match the "
                                 f"definition {tuple(s.name for s in specs)}")
        cls.ROS_TYPE = ros_type
        cls.DEFINITION = definition
        cls._FIELDS = specs
        cls._BY_NAME = {s.name: s for s in specs}
        cls._PLAIN = {s.name: {"float64": float, "string": str}[s.base] for s in specs
                      if not s.seq and s.base in ("float64", "string")}
        _REGISTRY[f"{package}/{name}"] = cls
        return cls
    return wrap


def _floats():
    return field(default_factory=lambda: array.array("d"))


def _bytes_seq():
    return field(default_factory=lambda: array.array("B"))


def _list():
    return field(default_factory=list)


def _msg(cls):
    return field(default_factory=cls)


# --------------------------------------------------------------------------------------------
# builtin_interfaces, std_msgs, geometry_msgs


@_message("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n")
class Time(_Message):
    """A point in time: ``sec`` [s] + ``nanosec`` [ns, 0..1e9)."""

    sec: int = 0
    nanosec: int = 0


@_message("builtin_interfaces/msg/Duration", "int32 sec\nuint32 nanosec\n")
class Duration(_Message):
    """A time span: ``sec`` [s] + ``nanosec`` [ns, 0..1e9); negative spans have sec < 0."""

    sec: int = 0
    nanosec: int = 0


@_message("std_msgs/msg/Header", "builtin_interfaces/Time stamp\nstring frame_id\n")
class Header(_Message):
    """Time stamp and coordinate frame of the data that follows."""

    stamp: Time = _msg(Time)
    frame_id: str = ""


@_message("std_msgs/msg/Float64", "float64 data\n")
class Float64(_Message):
    """One double-precision value (e.g. a setpoint [m])."""

    data: float = 0.0


@_message("std_msgs/msg/String", "string data\n")
class String(_Message):
    """One string (e.g. a device description as YAML)."""

    data: str = ""


@_message("std_msgs/msg/MultiArrayDimension", "string label\nuint32 size\nuint32 stride\n")
class MultiArrayDimension(_Message):
    """One dimension of a multi-array: label, size and stride [elements]."""

    label: str = ""
    size: int = 0
    stride: int = 0


@_message("std_msgs/msg/MultiArrayLayout", "MultiArrayDimension[] dim\nuint32 data_offset\n")
class MultiArrayLayout(_Message):
    """Layout of a multi-array's data; empty for a plain vector."""

    dim: list = _list()
    data_offset: int = 0


@_message("std_msgs/msg/Float64MultiArray", "MultiArrayLayout layout\nfloat64[] data\n")
class Float64MultiArray(_Message):
    """A vector of doubles (ros2_control forward-command convention: one per actuator)."""

    layout: MultiArrayLayout = _msg(MultiArrayLayout)
    data: array.array = _floats()


@_message("std_msgs/msg/ColorRGBA", "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n")
class ColorRGBA(_Message):
    """A colour, each channel in [0, 1]."""

    r: float = 0.0
    g: float = 0.0
    b: float = 0.0
    a: float = 0.0


@_message("geometry_msgs/msg/Point", "float64 x\nfloat64 y\nfloat64 z\n")
class Point(_Message):
    """A position [m]."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


@_message("geometry_msgs/msg/Quaternion",
          "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n")
class Quaternion(_Message):
    """An orientation as a unit quaternion (x, y, z, w); the default is the identity."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0


@_message("geometry_msgs/msg/Pose", "Point position\nQuaternion orientation\n")
class Pose(_Message):
    """Position [m] and orientation."""

    position: Point = _msg(Point)
    orientation: Quaternion = _msg(Quaternion)


@_message("geometry_msgs/msg/PoseStamped", "std_msgs/Header header\nPose pose\n")
class PoseStamped(_Message):
    """A pose with its time stamp and frame."""

    header: Header = _msg(Header)
    pose: Pose = _msg(Pose)


@_message("geometry_msgs/msg/Vector3", "float64 x\nfloat64 y\nfloat64 z\n")
class Vector3(_Message):
    """A free vector (units by context; marker scale [m])."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


# --------------------------------------------------------------------------------------------
# sensor_msgs, visualization_msgs (Jazzy's Marker: texture, uv_coordinates, mesh_file)


@_message("sensor_msgs/msg/CompressedImage",
          "std_msgs/Header header\nstring format\nuint8[] data\n")
class CompressedImage(_Message):
    """A compressed image (used here only inside Marker.texture)."""

    header: Header = _msg(Header)
    format: str = ""
    data: array.array = _bytes_seq()


@_message("sensor_msgs/msg/JointState",
          "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
          "float64[] velocity\nfloat64[] effort\n")
class JointState(_Message):
    """Per joint: name, position [m or rad], velocity [m/s or rad/s], effort [N or N·m]."""

    header: Header = _msg(Header)
    name: list = _list()
    position: array.array = _floats()
    velocity: array.array = _floats()
    effort: array.array = _floats()


@_message("visualization_msgs/msg/UVCoordinate", "float32 u\nfloat32 v\n")
class UVCoordinate(_Message):
    """A texture coordinate, each in [0, 1]."""

    u: float = 0.0
    v: float = 0.0


@_message("visualization_msgs/msg/MeshFile", "string filename\nuint8[] data\n")
class MeshFile(_Message):
    """A mesh file sent in the message (name for its extension, raw bytes)."""

    filename: str = ""
    data: array.array = _bytes_seq()


@_message("visualization_msgs/msg/Marker", """\
int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ARROW_STRIP=12

int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3

std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked

geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors

string texture_resource
sensor_msgs/CompressedImage texture
UVCoordinate[] uv_coordinates

string text

string mesh_resource
MeshFile mesh_file
bool mesh_use_embedded_materials
""")
class Marker(_Message):
    """An RViz/Foxglove marker: shape ``type``, pose [m], scale [m], colour, points [m]."""

    ARROW = 0
    CUBE = 1
    SPHERE = 2
    CYLINDER = 3
    LINE_STRIP = 4
    LINE_LIST = 5
    CUBE_LIST = 6
    SPHERE_LIST = 7
    POINTS = 8
    TEXT_VIEW_FACING = 9
    MESH_RESOURCE = 10
    TRIANGLE_LIST = 11
    ARROW_STRIP = 12
    ADD = 0
    MODIFY = 0
    DELETE = 2
    DELETEALL = 3

    header: Header = _msg(Header)
    ns: str = ""
    id: int = 0
    type: int = 0
    action: int = 0
    pose: Pose = _msg(Pose)
    scale: Vector3 = _msg(Vector3)
    color: ColorRGBA = _msg(ColorRGBA)
    lifetime: Duration = _msg(Duration)
    frame_locked: bool = False
    points: list = _list()
    colors: list = _list()
    texture_resource: str = ""
    texture: CompressedImage = _msg(CompressedImage)
    uv_coordinates: list = _list()
    text: str = ""
    mesh_resource: str = ""
    mesh_file: MeshFile = _msg(MeshFile)
    mesh_use_embedded_materials: bool = False


@_message("visualization_msgs/msg/MarkerArray", "Marker[] markers\n")
class MarkerArray(_Message):
    """Several markers published together."""

    markers: list = _list()


# --------------------------------------------------------------------------------------------
# diagnostic_msgs, rosgraph_msgs


@_message("diagnostic_msgs/msg/KeyValue", "string key\nstring value\n")
class KeyValue(_Message):
    """One named value of a diagnostic status."""

    key: str = ""
    value: str = ""


@_message("diagnostic_msgs/msg/DiagnosticStatus", """\
byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3

byte level
string name
string message
string hardware_id
KeyValue[] values
""")
class DiagnosticStatus(_Message):
    """State of one component; ``level`` is a byte: ``DiagnosticStatus.OK`` .. ``STALE``."""

    OK = b"\x00"
    WARN = b"\x01"
    ERROR = b"\x02"
    STALE = b"\x03"

    level: bytes = b"\x00"
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: list = _list()


@_message("diagnostic_msgs/msg/DiagnosticArray",
          "std_msgs/Header header\nDiagnosticStatus[] status\n")
class DiagnosticArray(_Message):
    """The statuses reported together at one time."""

    header: Header = _msg(Header)
    status: list = _list()


@_message("rosgraph_msgs/msg/Clock", "builtin_interfaces/Time clock\n")
class Clock(_Message):
    """Simulated time, published on /clock for nodes with use_sim_time."""

    clock: Time = _msg(Time)


# --------------------------------------------------------------------------------------------
# Registry, full text (rosbag2's concatenation) and REP-2011 type hash

MESSAGE_TYPES: dict[str, type] = {c.ROS_TYPE: c for c in _REGISTRY.values()}

_DELIMITER = "=" * 80 + "\n"


def _dependencies(cls) -> list[str]:
    """Names of the message types ``cls`` refers to, sorted as rosbag2's std::set sorts them."""
    return sorted({f.base for f in cls._FIELDS if f.prim is None})


def _full_text(cls) -> str:
    """rosbag2_cpp LocalMessageDefinitionSource::get_full_text for one of our types."""
    seen: set[str] = set()

    def append(c) -> str:
        text = c.DEFINITION
        for dep in _dependencies(c):
            if dep not in seen:
                seen.add(dep)
                text += "\n" + _DELIMITER + f"MSG: {dep}\n" + append(_REGISTRY[dep])
        return text
    return append(cls)


for _cls in _REGISTRY.values():
    _cls.FULL_TEXT = _full_text(_cls)


def message_class(type_name: str) -> type:
    """The class for ``pkg/msg/Type`` (or ``pkg/Type``); InputError if it is not one of ours."""
    cls = MESSAGE_TYPES.get(type_name) or _REGISTRY.get(type_name)
    if cls is None:
        raise InputError(f"{type_name!r} is not a flexgripper message type; known: "
                         + ", ".join(sorted(MESSAGE_TYPES)), where="type")
    return cls


def _class_of(msg_or_cls) -> type:
    cls = msg_or_cls if isinstance(msg_or_cls, type) else type(msg_or_cls)
    if not issubclass(cls, _Message) or not cls.ROS_TYPE:
        raise InputError(f"{cls.__name__} is not a flexgripper message class", where="message")
    return cls


_HASHES: dict[type, str] = {}


def type_hash(msg_or_cls) -> str:
    """REP-2011 type description hash ``RIHS01_<sha256>`` of a message type.

    The hash of the JSON type description (each type's name and fields with their type ids;
    no constants, defaults or comments) of the type and of every type it refers to, sorted by
    name. This is what Jazzy publishers advertise and ``ros2 bag record`` stores as
    ``type_description_hash`` (empty when unknown).
    """
    cls = _class_of(msg_or_cls)
    if cls in _HASHES:
        return _HASHES[cls]
    referenced: dict[str, dict] = {}

    def describe(c) -> dict:
        out = []
        for f in c._FIELDS:
            if f.prim is None:
                dep = _REGISTRY[f.base]
                if dep.ROS_TYPE not in referenced:
                    referenced[dep.ROS_TYPE] = describe(dep)
                type_id, nested = 1, dep.ROS_TYPE
            else:
                type_id, nested = f.prim.type_id, ""
            out.append({"name": f.name, "type": {
                "type_id": type_id + (_SEQUENCE_TYPE_ID_OFFSET if f.seq else 0),
                "capacity": 0, "string_capacity": 0, "nested_type_name": nested}})
        return {"type_name": c.ROS_TYPE, "fields": out}

    top = describe(cls)
    description = {"type_description": top,
                   "referenced_type_descriptions": [referenced[k] for k in sorted(referenced)]}
    digest = hashlib.sha256(json.dumps(description).encode()).hexdigest()
    _HASHES[cls] = f"RIHS01_{digest}"
    return _HASHES[cls]


# --------------------------------------------------------------------------------------------
# Plain dicts


def to_dict(msg) -> dict:
    """The message as JSON-compatible values: dicts, lists, numbers, strings; bytes -> int."""
    cls = _class_of(msg)
    out = {}
    for f in cls._FIELDS:
        v = getattr(msg, f.name)
        if f.seq and isinstance(v, list):     # lists can change in place: check them again
            _checked(cls.ROS_TYPE, f, v)
        if f.prim is None:
            out[f.name] = [to_dict(x) for x in v] if f.seq else to_dict(v)
        elif f.base == "byte":
            out[f.name] = [x[0] for x in v] if f.seq else v[0]
        else:
            out[f.name] = list(v) if f.seq else v
    return out


def _coerce(where: str, prim: _Prim, v):
    """A plain value (from JSON/YAML) converted to what the field stores."""
    if prim.py is bytes and isinstance(v, int) and not isinstance(v, bool):
        if not 0 <= v < 256:
            raise InputError(f"{v} is outside [0, 255]", where=where)
        return bytes([v])
    if prim.py is float and isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    return v


def from_dict(cls_or_type, data) -> Any:
    """A message of ``cls_or_type`` (a class or ``pkg/msg/Type``) from :func:`to_dict`'s form.

    Missing fields keep their defaults; ints are accepted for float fields and for ``byte``.
    Unknown fields and wrong types raise InputError naming ``Type.field`` (or ``[i]``).
    """
    cls = message_class(cls_or_type) if isinstance(cls_or_type, str) else _class_of(cls_or_type)
    if not isinstance(data, dict):
        raise InputError(f"must be a mapping, got {_describe(data)}", where=cls.ROS_TYPE)
    unknown = sorted(set(data) - set(cls._BY_NAME))
    if unknown:
        raise InputError(f"unknown field(s) {', '.join(map(str, unknown))} (fields: "
                         f"{', '.join(f.name for f in cls._FIELDS)})", where=cls.ROS_TYPE)
    kwargs = {}
    for name, v in data.items():
        f = cls._BY_NAME[name]
        where = f"{cls.ROS_TYPE}.{name}"
        if f.prim is None:
            sub = _REGISTRY[f.base]
            if f.seq:
                if not isinstance(v, (list, tuple)):
                    raise InputError(f"must be a list, got {_describe(v)}", where=where)
                v = [x if isinstance(x, sub) else from_dict(sub, x) for x in v]
            elif not isinstance(v, sub):
                v = from_dict(sub, v)
        elif f.seq and isinstance(v, (list, tuple)):
            v = [_coerce(f"{where}[{i}]", f.prim, x) for i, x in enumerate(v)]
        elif not f.seq:
            v = _coerce(where, f.prim, v)
        kwargs[name] = v
    return cls(**kwargs)


# --------------------------------------------------------------------------------------------
# CDR (the encoding rosbag2 records), through the rosbags Jazzy typestore's serialisers. Its
# generated code reads the fields by name, so our messages pass as they are; only the fields
# it reads differently are given to it converted: numeric sequences as numpy views of their
# array.array (no copy), ``byte`` as an int.

_TYPESTORE = None
_PLANS: dict[type, Any] = {}


def typestore():
    """The rosbags typestore of ROS 2 Jazzy (built once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def _plan(cls):
    """(field, kind, detail) of the fields the library reads differently, or None."""
    if cls in _PLANS:
        return _PLANS[cls]
    import numpy as np

    steps = []
    for f in cls._FIELDS:
        if f.prim is None:
            sub = _REGISTRY[f.base]
            if _plan(sub) is not None:
                steps.append((f.name, "messages" if f.seq else "message", sub))
        elif f.base == "byte":
            steps.append((f.name, "bytes" if f.seq else "byte", None))
        elif f.seq and f.prim.typecode:
            steps.append((f.name, "numbers", np.dtype(f.prim.typecode)))
        elif f.seq and f.base == "bool":
            steps.append((f.name, "bools", None))
    _PLANS[cls] = tuple(steps) or None
    return _PLANS[cls]


def _library_form(msg, cls):
    """The message as the library's serialiser reads it (itself when nothing differs)."""
    plan = _plan(cls)
    if plan is None:
        return msg
    import numpy as np
    from types import SimpleNamespace

    out = SimpleNamespace(**{f.name: getattr(msg, f.name) for f in cls._FIELDS})
    for name, kind, detail in plan:
        v = getattr(msg, name)
        if kind == "message":
            v = _library_form(v, detail)
        elif kind == "messages":
            v = [_library_form(x, detail) for x in v]
        elif kind == "byte":
            v = v[0]
        elif kind == "bytes":
            v = np.array([x[0] for x in v], dtype=np.uint8)
        elif kind == "numbers":
            v = np.frombuffer(v, dtype=detail) if isinstance(v, array.array) else \
                np.asarray(v, dtype=detail)
        else:
            v = np.asarray(v, dtype=bool)
        setattr(out, name, v)
    return out


def to_cdr(msg) -> bytes:
    """The message serialised as ROS 2 CDR (little endian, with the 4-byte header)."""
    cls = _class_of(msg)
    for f in cls._FIELDS:                   # lists can change in place: check them again
        if f.seq:
            v = getattr(msg, f.name)
            if isinstance(v, list):
                _checked(cls.ROS_TYPE, f, v)
    try:
        return bytes(typestore().serialize_cdr(_library_form(msg, cls), cls.ROS_TYPE))
    except Exception as exc:    # struct.error, ValueError...: a value changed in place
        raise InputError(f"cannot be CDR-encoded: {exc}", where=cls.ROS_TYPE) from None


def from_decoded(cls, obj):
    """Our message from an object with the same fields (a decoder's form: numpy arrays or
    lists for sequences, ints for ``byte``).

    Trusted input (a decoder's output for the same layout): values are converted to what
    rclpy stores, without re-checking them.
    """
    msg = object.__new__(cls)
    for f in cls._FIELDS:
        v = getattr(obj, f.name)
        if f.prim is None:
            sub = _REGISTRY[f.base]
            v = [from_decoded(sub, x) for x in v] if f.seq else from_decoded(sub, v)
        elif f.base == "byte":
            v = [bytes([int(x)]) for x in v] if f.seq else bytes([int(v)])
        elif f.seq:
            v = _as_stored(f.prim, v)
        elif f.prim.py is not str:
            v = f.prim.py(v)                   # numpy scalars as the Python type rclpy keeps
        object.__setattr__(msg, f.name, v)
    return msg


def _as_stored(prim: _Prim, v):
    if not prim.typecode:
        return [prim.py(x) for x in v]
    out = array.array(prim.typecode)
    if hasattr(v, "tobytes") and getattr(v, "dtype", None) is not None and \
            v.dtype.itemsize == out.itemsize and v.dtype.kind in "fiu":
        out.frombytes(v.astype(v.dtype.newbyteorder("=")).tobytes())
    else:
        out.extend(v)
    return out


def from_cdr(cls_or_type, data: bytes):
    """A message of ``cls_or_type`` decoded from ROS 2 CDR bytes."""
    cls = message_class(cls_or_type) if isinstance(cls_or_type, str) else _class_of(cls_or_type)
    try:
        return from_decoded(cls, typestore().deserialize_cdr(bytes(data), cls.ROS_TYPE))
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"cannot decode {len(data)} bytes of CDR: {exc}",
                         where=cls.ROS_TYPE) from None


# --------------------------------------------------------------------------------------------
# builtin_interfaces time helpers

_NS = 1_000_000_000


def _split_ns(ns, where: str) -> tuple[int, int]:
    try:
        ns = operator.index(ns)
    except TypeError:
        raise InputError(f"must be an integer number of nanoseconds, got {_describe(ns)} "
                         f"{ns!r}", where=where) from None
    sec, nanosec = divmod(ns, _NS)
    if not -2**31 <= sec < 2**31:
        raise InputError(f"{ns} ns is outside the int32 seconds range of "
                         "builtin_interfaces", where=where)
    return sec, nanosec


def time_from_ns(ns, out=None):
    """A builtin_interfaces/Time for ``ns`` nanoseconds [ns >= 0]; fills ``out`` if given.

    ``out`` may be any Time-like object (ours or rclpy's ``msg.header.stamp``); it is returned.
    """
    sec, nanosec = _split_ns(ns, "time_ns")
    if sec < 0:
        raise InputError(f"must be >= 0, got {ns}", where="time_ns")
    out = Time() if out is None else out
    out.sec, out.nanosec = sec, nanosec
    return out


def duration_from_ns(ns, out=None):
    """A builtin_interfaces/Duration for ``ns`` nanoseconds (may be negative: sec < 0,
    0 <= nanosec < 1e9, as rclpy's Duration.to_msg); fills ``out`` if given."""
    sec, nanosec = _split_ns(ns, "duration_ns")
    out = Duration() if out is None else out
    out.sec, out.nanosec = sec, nanosec
    return out


def to_ns(t) -> int:
    """Nanoseconds of a Time or Duration (ours or rclpy's): sec·1e9 + nanosec."""
    return int(t.sec) * _NS + int(t.nanosec)
