"""ROS 2 Jazzy messages as plain Python dataclasses, for running node logic without ROS.

Each class is made from the rosbags Jazzy typestore's definition of its message (field names,
order, types, constants) with rclpy's defaults (``Quaternion().w == 1.0``), so code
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
- ``DEFINITION``: its own ``.msg`` field and constant lines, as Jazzy's file writes them;
- ``FULL_TEXT``: the definition with all its dependencies, concatenated the way rosbag2
  stores it as an MCAP ``ros2msg`` schema (rosbag2_cpp ``LocalMessageDefinitionSource``: the
  top-level text, then for each dependency not yet written, in sorted order and depth first,
  a line of 80 ``=``, a line ``MSG: pkg/Type`` and that type's text).

Module functions: :func:`new` (a message by type name or class: defaults filled, each
given field checked), :func:`to_cdr` / :func:`from_cdr` (CDR via the rosbags Jazzy typestore),
:func:`to_dict` / :func:`from_dict` (JSON-compatible plain values), :func:`time_from_ns` /
:func:`duration_from_ns` / :func:`to_ns` (builtin_interfaces time), :func:`type_hash`
(REP-2011 RIHS01, what rosbag2 Jazzy records as ``type_description_hash``),
:func:`message_class` and :data:`MESSAGE_TYPES`.

The jobs by module: ``_base`` (primitive types, fields, the checked message base), ``_gen``
(a class from the typestore: fields, constants, defaults, constructor, .msg text), ``_types``
(the classes and their docs, the registry, full text, type hash and :func:`new`), ``_codec``
(plain dicts, CDR, time helpers).
"""

from __future__ import annotations

from ._base import _REGISTRY, _checked
from ._codec import (duration_from_ns, from_cdr, from_decoded, from_dict, time_from_ns,
                     to_cdr, to_dict, to_ns)
from ._gen import typestore
from ._types import (Time, Duration, Header, Float64, String, MultiArrayDimension,
                     MultiArrayLayout, Float64MultiArray, ColorRGBA, Point, Quaternion, Pose,
                     PoseStamped, Vector3, Wrench, WrenchStamped, CompressedImage, JointState,
                     UVCoordinate,
                     MeshFile, Marker, MarkerArray, KeyValue, DiagnosticStatus,
                     DiagnosticArray, Clock, MESSAGE_TYPES, _class_of, message_class, new,
                     type_hash)

__all__ = [
    "Time", "Duration", "Header", "Float64", "String", "MultiArrayDimension", "MultiArrayLayout",
    "Float64MultiArray", "ColorRGBA", "Point", "Quaternion", "Pose", "PoseStamped", "Vector3",
    "Wrench", "WrenchStamped",
    "CompressedImage", "JointState", "UVCoordinate", "MeshFile", "Marker", "MarkerArray",
    "KeyValue", "DiagnosticStatus", "DiagnosticArray", "Clock",
    "MESSAGE_TYPES", "message_class", "new", "to_cdr", "from_cdr", "from_decoded", "to_dict",
    "from_dict", "time_from_ns", "duration_from_ns", "to_ns", "type_hash", "typestore",
]

# used from here by the recording and the tests
_ALSO_EXPORTED = (_REGISTRY, _checked, _class_of)
