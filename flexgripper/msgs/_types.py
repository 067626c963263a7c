"""The message classes, made from the rosbags Jazzy typestore (each with its one-line doc),
their registry, the full text rosbag2 stores as a schema, the REP-2011 type hash, and
:func:`new`."""

from __future__ import annotations

from ..errors import InputError
from ._base import _REGISTRY, _Message
from ._gen import generate, typestore

# --------------------------------------------------------------------------------------------
# .msg texts kept as Jazzy's files write them, for the three types where the library's text
# (_gen.library_text, which all the others use) differs; each says how.

# the library drops the written defaults; the class takes them from here (w = 1.0)
_QUATERNION_TEXT = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"

# the library drops the blank lines between the groups
_MARKER_TEXT = """\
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
"""

# the library drops the blank line after the constants
_DIAGNOSTIC_STATUS_TEXT = """\
byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3

byte level
string name
string message
string hardware_id
KeyValue[] values
"""


def _define(ros_type: str, doc: str, text: str | None = None) -> type:
    return generate(ros_type, doc, __name__, text)


# --------------------------------------------------------------------------------------------
# builtin_interfaces, std_msgs, geometry_msgs (dependencies before the types that hold them)

Time = _define("builtin_interfaces/msg/Time",
               "A point in time: ``sec`` [s] + ``nanosec`` [ns, 0..1e9).")
Duration = _define("builtin_interfaces/msg/Duration",
                   "A time span: ``sec`` [s] + ``nanosec`` [ns, 0..1e9); negative spans have "
                   "sec < 0.")
Header = _define("std_msgs/msg/Header",
                 "Time stamp and coordinate frame of the data that follows.")
Float64 = _define("std_msgs/msg/Float64", "One double-precision value (e.g. a setpoint [m]).")
String = _define("std_msgs/msg/String", "One string (e.g. a device description as YAML).")
MultiArrayDimension = _define("std_msgs/msg/MultiArrayDimension",
                              "One dimension of a multi-array: label, size and stride "
                              "[elements].")
MultiArrayLayout = _define("std_msgs/msg/MultiArrayLayout",
                           "Layout of a multi-array's data; empty for a plain vector.")
Float64MultiArray = _define("std_msgs/msg/Float64MultiArray",
                            "A vector of doubles (ros2_control forward-command convention: "
                            "one per actuator).")
ColorRGBA = _define("std_msgs/msg/ColorRGBA", "A colour, each channel in [0, 1].")
Point = _define("geometry_msgs/msg/Point", "A position [m].")
Quaternion = _define("geometry_msgs/msg/Quaternion",
                     "An orientation as a unit quaternion (x, y, z, w); the default is the "
                     "identity.", _QUATERNION_TEXT)
Pose = _define("geometry_msgs/msg/Pose", "Position [m] and orientation.")
PoseStamped = _define("geometry_msgs/msg/PoseStamped",
                      "A pose with its time stamp and frame.")
Vector3 = _define("geometry_msgs/msg/Vector3",
                  "A free vector (units by context; marker scale [m]).")
Wrench = _define("geometry_msgs/msg/Wrench", "A force [N] and a torque [N m].")
WrenchStamped = _define("geometry_msgs/msg/WrenchStamped",
                        "A wrench with its time stamp and frame (a jaw's contact force).")

# --------------------------------------------------------------------------------------------
# sensor_msgs, visualization_msgs (Jazzy's Marker: texture, uv_coordinates, mesh_file)

CompressedImage = _define("sensor_msgs/msg/CompressedImage",
                          "A compressed image (used here only inside Marker.texture).")
JointState = _define("sensor_msgs/msg/JointState",
                     "Per joint: name, position [m or rad], velocity [m/s or rad/s], effort "
                     "[N or N·m].")
UVCoordinate = _define("visualization_msgs/msg/UVCoordinate",
                       "A texture coordinate, each in [0, 1].")
MeshFile = _define("visualization_msgs/msg/MeshFile",
                   "A mesh file sent in the message (name for its extension, raw bytes).")
Marker = _define("visualization_msgs/msg/Marker",
                 "An RViz/Foxglove marker: shape ``type``, pose [m], scale [m], colour, "
                 "points [m].", _MARKER_TEXT)
MarkerArray = _define("visualization_msgs/msg/MarkerArray",
                      "Several markers published together.")

# --------------------------------------------------------------------------------------------
# diagnostic_msgs, rosgraph_msgs

KeyValue = _define("diagnostic_msgs/msg/KeyValue", "One named value of a diagnostic status.")
DiagnosticStatus = _define("diagnostic_msgs/msg/DiagnosticStatus",
                           "State of one component; ``level`` is a byte: "
                           "``DiagnosticStatus.OK`` .. ``STALE``.", _DIAGNOSTIC_STATUS_TEXT)
DiagnosticArray = _define("diagnostic_msgs/msg/DiagnosticArray",
                          "The statuses reported together at one time.")
Clock = _define("rosgraph_msgs/msg/Clock",
                "Simulated time, published on /clock for nodes with use_sim_time.")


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


# ours, not the library's generate_msgdef: that lists dependencies as first met, not sorted,
# and writes no blank line before each delimiter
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


def _resolve(type_or_cls) -> type:
    """Our class for a type name (``pkg/msg/Type``, ``pkg/Type``) or a class (or message)."""
    return message_class(type_or_cls) if isinstance(type_or_cls, str) else _class_of(type_or_cls)


def _check_names(cls, names) -> None:
    """InputError naming the type if any of ``names`` is not one of its fields."""
    unknown = sorted(set(names) - set(cls._BY_NAME))
    if unknown:
        raise InputError(f"unknown field(s) {', '.join(map(str, unknown))} (fields: "
                         f"{', '.join(f.name for f in cls._FIELDS)})", where=cls.ROS_TYPE)


def new(type_or_cls, **fields):
    """A message of ``type_or_cls`` (``"geometry_msgs/msg/PoseStamped"``, ``"pkg/Type"`` or a
    class) with ``fields`` set and every other field at its default, as rclpy gives it.

    Each value is checked as an assignment checks it; a bad value or a field the type does
    not have raises InputError naming ``Type.field`` (or the type).
    """
    cls = _resolve(type_or_cls)
    _check_names(cls, fields)
    return cls(**fields)


_HASHES: dict[type, str] = {}


def type_hash(msg_or_cls) -> str:
    """REP-2011 type description hash ``RIHS01_<sha256>`` of a message type.

    The hash of the JSON type description (each type's name and fields with their type ids;
    no constants, defaults or comments) of the type and of every type it refers to, sorted by
    name. This is what Jazzy publishers advertise and ``ros2 bag record`` stores as
    ``type_description_hash`` (empty when unknown); the library computes it.
    """
    cls = _class_of(msg_or_cls)
    if cls not in _HASHES:
        _HASHES[cls] = typestore().hash_rihs01(cls.ROS_TYPE)
    return _HASHES[cls]
