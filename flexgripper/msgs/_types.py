"""The message classes (Jazzy's field lines and constants), their registry, the full text
rosbag2 stores as a schema, and the REP-2011 type hash."""

from __future__ import annotations

import array
import hashlib
import json
from dataclasses import field

from ..errors import InputError


from ._base import _REGISTRY, _SEQUENCE_TYPE_ID_OFFSET, _Message, _message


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
