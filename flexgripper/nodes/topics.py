"""The ROS interface (SPEC section 4): topic names, types and QoS, in one table.

QoS, and why:

- ``force_command``, ``joint_command``, ``voltage_command``, ``setpoint``: reliable, keep
  last 10 — commands
  must not be dropped (ros2_control's forward-command controllers subscribe reliably
  too);
- ``joint_states``: reliable, keep last 10 — the ROS convention (joint_state_broadcaster),
  so that robot_state_publisher and ros2_control's topic-based interfaces connect;
- ``point_c``, ``point_c_measured``, ``strain``: sensor data (best effort, keep last 5) —
  the 1 kHz state and feedback of the controller, where the newest sample matters and a
  late one is worthless; a reliable subscriber does not match them (``ros2 bag record``
  adapts to what is offered);
- ``markers``, ``diagnostics``: reliable, keep last 10 — low rate, and RViz and the
  diagnostic aggregator subscribe reliably;
- ``device_description``: reliable, transient local, keep last 1 — latched like
  ``robot_description``: a recorder or tool that starts later still gets it;
- ``/clock``: reliable, keep last 1 — only the newest time matters; rclpy's time source
  subscribes with a compatible (best-effort) profile;
- ``contact_<jaw>`` (one per jaw of the mechanism), ``object_pose``: sensor data, like
  ``point_c`` — the device's 1 kHz state while an object is placed;
- ``object_pull``, ``grip_force_setpoint``: reliable, keep last 10 — commands.
"""

from __future__ import annotations

__all__ = ["TOPICS", "topic_type", "topic_qos", "NAMESPACE", "SIM_NODE", "CONTROLLER_NODE",
           "RECORDER_NODE", "CONTACT_TOPIC", "contact_topic", "device_topics"]

NAMESPACE = "gripper"
CONTACT_TOPIC = "contact_*"
SIM_NODE = "gripper_sim"
CONTROLLER_NODE = "gripper_controller"
RECORDER_NODE = "gripper_recorder"

#: name (relative to the namespace, or absolute) -> (ROS type, QoS preset, depth)
TOPICS = {
    "force_command": ("std_msgs/msg/Float64MultiArray", "reliable", 10),
    "joint_command": ("sensor_msgs/msg/JointState", "reliable", 10),
    # a device of piezo stacks (flexgripper.piezo): one voltage [V] per actuator
    "voltage_command": ("std_msgs/msg/Float64MultiArray", "reliable", 10),
    "joint_states": ("sensor_msgs/msg/JointState", "reliable", 10),
    "point_c": ("geometry_msgs/msg/PoseStamped", "sensor_data", 5),
    # what the device's sensors read (flexgripper.sensing): point C along the controlled
    # axis, the other axes at rest; one strain [-] per gauged hinge, named in layout.dim[0]
    "point_c_measured": ("geometry_msgs/msg/PoseStamped", "sensor_data", 5),
    "strain": ("std_msgs/msg/Float64MultiArray", "sensor_data", 5),
    "markers": ("visualization_msgs/msg/MarkerArray", "reliable", 10),
    "diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", "reliable", 10),
    "setpoint": ("std_msgs/msg/Float64", "reliable", 10),
    "device_description": ("std_msgs/msg/String", "latched", 1),
    "/clock": ("rosgraph_msgs/msg/Clock", "reliable", 1),
    # an object between the jaws (flexgripper.contact): the force on it from each jaw, at
    # the contact point, as a wrench about gripper_base's origin [N, N m]; its pose; an
    # external force on it [N]; the grip force the controller holds [N]
    CONTACT_TOPIC: ("geometry_msgs/msg/WrenchStamped", "sensor_data", 5),
    "object_pose": ("geometry_msgs/msg/PoseStamped", "sensor_data", 5),
    "object_pull": ("geometry_msgs/msg/WrenchStamped", "reliable", 10),
    "grip_force_setpoint": ("std_msgs/msg/Float64", "reliable", 10),
}


def contact_topic(jaw: str) -> str:
    """The topic of one jaw's contact wrench."""
    return CONTACT_TOPIC.replace("*", jaw)


#: the topics of an object between the jaws (recorded when a run has one)
OBJECT_TOPICS = ("object_pose", "object_pull", "grip_force_setpoint")


def device_topics(jaws=None) -> list:
    """The topics a recorder takes: the interface's, and with ``jaws`` (their names) the
    object's and one contact topic per jaw."""
    names = [n for n in TOPICS if n not in ("/clock", CONTACT_TOPIC) + OBJECT_TOPICS]
    if jaws is None:
        return names
    return names + list(OBJECT_TOPICS) + [contact_topic(j) for j in jaws]


def _key(name: str) -> str:
    if name in TOPICS:
        return name
    last = name.rsplit("/", 1)[-1]
    return CONTACT_TOPIC if last.startswith(CONTACT_TOPIC[:-1]) else last


def topic_type(name: str) -> str:
    return TOPICS[_key(name)][0]


def topic_qos(name: str) -> dict:
    """The QoS profile offered on a topic, in flexgripper.recording's dict form."""
    from ..recording import QOS_PRESETS

    _, preset, depth = TOPICS[_key(name)]
    return dict(QOS_PRESETS[preset], depth=depth)
