"""What every rclpy adapter shares: parameters, QoS, message classes, spinning.

Only the modules in ``flexgripper.ros`` import rclpy and the ROS message packages; the node
logic they wrap is in ``flexgripper.nodes`` and runs without ROS.
"""

from __future__ import annotations

from types import SimpleNamespace

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..errors import InputError
from ..nodes.params import Param, validate
from ..nodes.topics import topic_qos, topic_type

__all__ = ["ros_msgs", "qos_for", "ros_type", "topic_class", "declare", "on_set_guard", "spin",
           "main_for", "logic_log"]


def ros_msgs() -> SimpleNamespace:
    """The rclpy message classes under the names flexgripper.msgs uses."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Point, PoseStamped, WrenchStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import (Float64, Float64MultiArray, MultiArrayDimension,
                              MultiArrayLayout, String)
    from visualization_msgs.msg import Marker, MarkerArray

    return SimpleNamespace(DiagnosticArray=DiagnosticArray, DiagnosticStatus=DiagnosticStatus,
                           KeyValue=KeyValue, Point=Point, PoseStamped=PoseStamped, Clock=Clock,
                           JointState=JointState, Float64=Float64, String=String,
                           Float64MultiArray=Float64MultiArray,
                           MultiArrayDimension=MultiArrayDimension,
                           MultiArrayLayout=MultiArrayLayout, Marker=Marker,
                           MarkerArray=MarkerArray, WrenchStamped=WrenchStamped)


def ros_type(type_name: str):
    """The rclpy message class of e.g. 'std_msgs/msg/Float64'."""
    import importlib

    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def topic_class(topic: str):
    """The rclpy message class of a topic of the interface (the table in nodes.topics)."""
    return ros_type(topic_type(topic))


def qos_for(topic: str, depth: int | None = None) -> QoSProfile:
    """The QoS of a topic of the interface (flexgripper.nodes.topics says which and why);
    ``depth``: a subscriber's own history instead of the table's."""
    q = topic_qos(topic)
    if depth is not None:
        q["depth"] = depth
    reliability = (ReliabilityPolicy.RELIABLE if q["reliability"] == "reliable"
                   else ReliabilityPolicy.BEST_EFFORT)
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if q["durability"] == "transient_local"
                  else DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=q["depth"], reliability=reliability,
                      durability=durability)


def logic_log(node):
    """``log(level, text)`` for the node logic (level info, warn, error or debug) on the
    node's rclpy logger. One call site per severity: rclpy remembers the severity of each
    call site and raises ValueError when one logs at another."""
    def log(level, text):
        logger = node.get_logger()
        if level in ("warn", "warning"):
            logger.warning(text)
        elif level == "error":
            logger.error(text)
        elif level == "debug":
            logger.debug(text)
        else:
            logger.info(text)
    return log


def _descriptor(p: Param) -> ParameterDescriptor:
    d = ParameterDescriptor(description=p.description, read_only=p.read_only)
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(map(str, p.choices))
    if p.low is not None and p.high is not None:
        if p.kind is float:
            d.floating_point_range = [FloatingPointRange(from_value=float(p.low),
                                                         to_value=float(p.high), step=0.0)]
        elif p.kind is int:
            d.integer_range = [IntegerRange(from_value=int(p.low), to_value=int(p.high), step=1)]
    return d


def declare(node, decls) -> dict:
    """Declare the parameters with descriptors and ranges; return the validated values.

    A value from a parameter file that is outside its range or of the wrong type raises
    InputError naming the parameter (rclpy's own exception is turned into that message).
    """
    values = {}
    problems = []
    for p in decls:
        try:
            values[p.name] = node.declare_parameter(p.name, p.default, _descriptor(p)).value
        except Exception as exc:  # rclpy's InvalidParameterValue/TypeException and kin
            problems.append(f"{p.name}: {exc}")
    if problems:
        raise InputError(problems, where=f"node {node.get_fully_qualified_name()} parameters")
    return validate(values, decls, where=f"node {node.get_fully_qualified_name()} parameters")


def on_set_guard(node, decls, apply):
    """Refuse a parameter change that fails the shared validation, naming the parameter."""
    by_name = {p.name: p for p in decls}

    def callback(params):
        current = {p.name: node.get_parameter(p.name).value for p in decls}
        for prm in params:
            if prm.name in by_name:
                current[prm.name] = prm.value
        try:
            valid = validate(current, decls)
        except InputError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        apply(valid, [prm.name for prm in params if prm.name in by_name])
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(callback)


def spin(node, cleanup=None) -> int:
    """Spin until Ctrl-C or SIGTERM (rclpy installs handlers for both), then clean up."""
    code = 0
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # a callback that was running when SIGTERM shut the context down fails to publish:
        # that is the shutdown, not an error; anything else is
        if node.context.ok():
            raise
    finally:
        # Ctrl-C in a terminal, or a launch shutting down, signals the node more than once:
        # a second signal must not interrupt the cleanup (a recorder closing its bag)
        _ignore_signals()
        if cleanup is not None:
            try:
                cleanup()
            except Exception as exc:  # report, but still shut down cleanly
                node.get_logger().error(f"while shutting down: {exc}")
                code = 1
        node.destroy_node()
        rclpy.try_shutdown()
    return code


def _ignore_signals() -> None:
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)


def main_for(node_class, label: str, args=None, cleanup: str | None = None) -> int:
    """``main()`` of a node: init, build (bad parameters: a message naming them, exit 2),
    spin until Ctrl-C or SIGTERM, clean up (the node's method ``cleanup``), shut down."""
    import sys

    rclpy.init(args=args)
    try:
        node = node_class()
    except InputError as exc:
        print(f"{label}: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    return spin(node, cleanup=getattr(node, cleanup) if cleanup else None)
