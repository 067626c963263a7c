"""``ros2 run flexgripper controller_node``: closed-loop positioning of point C (thin adapter).

Subscribes ``setpoint`` (std_msgs/Float64, desired displacement of point C from rest along
its controlled axis [m]) and ``point_c`` (geometry_msgs/PoseStamped); publishes
``force_command`` (std_msgs/Float64MultiArray [N]) or, with ``command_topic``
joint_command, ``joint_command`` (sensor_msgs/JointState, stamped with the sample it
answers) in reply to each point-C sample (or at ``control_rate``: parameter ``trigger``)
and its state in ``diagnostics``. The design and the control law are
``flexgripper.nodes.controller`` (tested without ROS); this module only declares the
parameters and wires the topics.
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from ..control.identification import load_identified
from ..mechanism import load_model
from ..nodes.controller import ControllerNode
from ..nodes.params import CONTROLLER_PARAMS
from ..nodes.topics import CONTROLLER_NODE, NAMESPACE
from ..paths import config_path, resolve_mechanism
from .common import declare, main_for, on_set_guard, qos_for, ros_msgs, topic_class

__all__ = ["ControllerRosNode", "main"]


class ControllerRosNode(Node):
    def __init__(self, **kwargs):
        super().__init__(CONTROLLER_NODE, namespace=kwargs.pop("namespace", NAMESPACE),
                         **kwargs)
        params = declare(self, CONTROLLER_PARAMS)
        model = load_model(resolve_mechanism(params["mechanism"] or "gripper"))
        tf_path = params["tf_file"] or str(config_path("identified_tf.yaml"))
        plant = load_identified(tf_path).tf
        self.logic = ControllerNode(model, plant, params, ros_msgs(), log=self._log)
        cmd = params["command_topic"]
        self.pub_cmd = self.create_publisher(topic_class(cmd), cmd, qos_for(cmd))
        from diagnostic_msgs.msg import DiagnosticArray
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics",
                                              qos_for("diagnostics"))
        self.create_subscription(Float64, "setpoint", self.logic.on_setpoint,
                                 qos_for("setpoint"))
        self.create_subscription(PoseStamped, "point_c", self._on_point_c,
                                 qos_for("point_c"))
        self.create_service(Trigger, "~/reset", self._on_reset)
        if params["trigger"] == "timer":
            self.create_timer(1.0 / params["control_rate"], self._tick)
        self.diag_timer = self.create_timer(1.0 / params["diagnostics_rate"], self._diag)
        on_set_guard(self, CONTROLLER_PARAMS, self._on_params)
        rep = self.logic.design.report
        self.get_logger().info(
            f"{self.logic.design.kind} controller at {params['control_rate']:g} Hz from "
            f"{tf_path}: gain margin {rep['gain_margin_db']:.1f} dB, phase margin "
            f"{rep['phase_margin_deg']:.1f} deg, bandwidth "
            f"{rep['closed_loop_bandwidth_hz']:.1f} Hz, predicted settling "
            f"{rep['predicted_settling_time'] * 1e3:.1f} ms")

    def _on_params(self, valid, changed):
        """Run-time changes: the law reads its parameters when it uses them; the
        diagnostics timer is rebuilt at its new rate."""
        self.logic.params.update(valid)
        if "diagnostics_rate" in changed:
            self.destroy_timer(self.diag_timer)
            self.diag_timer = self.create_timer(1.0 / valid["diagnostics_rate"], self._diag)

    def _log(self, level, text):
        getattr(self.get_logger(), "warning" if level == "warn" else level)(text)

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_point_c(self, msg):
        for _, out in self.logic.on_point_c(msg, self._now()):
            self.pub_cmd.publish(out)

    def _tick(self):
        for _, msg in self.logic.on_timer(self._now()):
            self.pub_cmd.publish(msg)

    def _diag(self):
        for _, msg in self.logic.diagnostics(self._now()):
            self.pub_diag.publish(msg)

    def _on_reset(self, request, response):
        response.success, response.message = self.logic.on_reset()
        return response


def main(args=None) -> int:
    return main_for(ControllerRosNode, "controller_node", args)


if __name__ == "__main__":
    sys.exit(main())
