"""``ros2 run flexgripper controller_node``: closed-loop positioning of point C (thin adapter).

Subscribes ``setpoint`` (std_msgs/Float64, desired displacement of point C from rest along
its controlled axis [m]) and ``point_c`` (geometry_msgs/PoseStamped); publishes
``force_command`` (std_msgs/Float64MultiArray [N]) or, with ``command_topic``
joint_command, ``joint_command`` (sensor_msgs/JointState, stamped with the sample it
answers) in reply to each point-C sample (or at ``control_rate``: parameter ``trigger``)
and its state in ``diagnostics``. With a mechanism that has jaws it also serves the
``gripper_cmd`` action (control_msgs/action/GripperCommand: ``position`` the gap between the
jaws' faces [m], ``max_effort`` the grip force [N]) and subscribes ``grip_force_setpoint``
(std_msgs/Float64 [N]). The design, the control law and the grasp are
``flexgripper.nodes.controller`` and ``flexgripper.nodes.grasp`` (tested without ROS); this
module only declares the parameters and wires the topics and the action.

The action's execute callback is a coroutine: it waits for the control loop, which runs in
the point_c callbacks, by yielding to the executor (resumed at each of its wakes), so the
node keeps its single-threaded executor and no thread is blocked while a goal runs. A goal
ends like ros2_controllers' gripper action: succeeded when the gap is reached or the jaws
stall on the object at the goal's grip force, aborted otherwise (refused, preempted by a new
goal or by ``grip_force_setpoint``, the force beyond the actuator); a cancelled goal holds
the jaws where they are.
"""

from __future__ import annotations

import sys
import threading

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from ..control.identification import load_identified
from ..mechanism import load_model
from ..nodes.controller import ControllerNode, check_transfer_function
from ..nodes.params import CONTROLLER_PARAMS
from ..nodes.topics import CONTROLLER_NODE, NAMESPACE
from ..paths import config_path, resolve_mechanism
from .common import declare, logic_log, main_for, on_set_guard, qos_for, ros_msgs, topic_class
from .intake import Intake

__all__ = ["ControllerRosNode", "main"]

#: feedback of a running gripper_cmd goal every this many point-C samples
FEEDBACK_EVERY = 10


class _NextWake:
    """Awaitable: give the executor back; the task resumes at its next wake (a point-C
    sample, a timer, a request)."""

    def __await__(self):
        yield


class _Run:
    """A gripper_cmd goal being executed: the node logic's goal, what it reported when it
    ended (set by the point-C callback at the sample it ended on) and samples seen."""

    def __init__(self, goal):
        self.goal, self.final, self.samples = goal, None, 0


class ControllerRosNode(Node):
    def __init__(self, **kwargs):
        super().__init__(CONTROLLER_NODE, namespace=kwargs.pop("namespace", NAMESPACE),
                         **kwargs)
        self._logic_log = logic_log(self)
        params = declare(self, CONTROLLER_PARAMS)
        model = load_model(resolve_mechanism(params["mechanism"] or "gripper"))
        tf_path = params["tf_file"] or str(config_path("identified_tf.yaml"))
        ident = load_identified(tf_path)
        warnings = check_transfer_function(model, ident, tf_path)
        plant = ident.tf
        self.logic = ControllerNode(model, plant, params, ros_msgs(), log=self._log)
        for warning in warnings:
            self._log("warn", warning)
        # the action's coroutine runs outside the node's callback group (an executor
        # task): with a multi-threaded executor it could meet a point_c callback
        self._lock = threading.Lock()
        self._runs: list[_Run] = []
        self._closing = False
        cmd = params["command_topic"]
        self.pub_cmd = self.create_publisher(topic_class(cmd), cmd, qos_for(cmd))
        from diagnostic_msgs.msg import DiagnosticArray
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics",
                                              qos_for("diagnostics"))
        self.create_subscription(Float64, "setpoint", self._on_setpoint, qos_for("setpoint"))
        fb = params["feedback"]           # point_c_measured (the sensor) or point_c
        # the newest sample only: a controller that falls behind answers the sample just
        # published, not a queue of older ones (with the table's 5, a stall left every later
        # command 5 samples late: 5 ms at the 90th percentile in real time, 1.6 ms with 1);
        # taken on a thread of its own (flexgripper.ros.intake: a wake of the executor per
        # sample took half of a core), which wakes the executor for a running goal's task
        self._wake = self.create_guard_condition(lambda: None)
        self.intake = Intake(self, "feedback", after=self._wake_goals)
        self.intake.subscribe(PoseStamped, fb, self._on_point_c, qos_for(fb, depth=1))
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.action = None
        if self.logic.grasp is not None:
            self.create_subscription(topic_class("grip_force_setpoint"), "grip_force_setpoint",
                                     self._on_grip_force, qos_for("grip_force_setpoint"))
            self._start_action()
        if params["trigger"] == "timer":
            self.create_timer(1.0 / params["control_rate"], self._tick)
        self.diag_timer = self.create_timer(1.0 / params["diagnostics_rate"], self._diag)
        on_set_guard(self, CONTROLLER_PARAMS, self._on_params)
        self.intake.start()
        rep = self.logic.design.report
        self.get_logger().info(
            f"{self.logic.design.kind} controller at {params['control_rate']:g} Hz from "
            f"{tf_path}: gain margin {rep['gain_margin_db']:.1f} dB, phase margin "
            f"{rep['phase_margin_deg']:.1f} deg, bandwidth "
            f"{rep['closed_loop_bandwidth_hz']:.1f} Hz, predicted settling "
            f"{rep['predicted_settling_time'] * 1e3:.1f} ms" + (
                f"; designed for a loop delay of {rep['loop_delay'] * 1e3:g} ms, stable with "
                f"up to {rep['tolerated_delay'] * 1e3:g} ms" if "tolerated_delay" in rep
                else ""))

    def _start_action(self):
        try:
            from control_msgs.action import GripperCommand
        except ImportError:
            self.get_logger().warning("control_msgs is not installed: no gripper_cmd action "
                                      "(grip_force_setpoint still grips)")
            return
        from rclpy.action import ActionServer, CancelResponse, GoalResponse
        from rclpy.callback_groups import ReentrantCallbackGroup

        self._GripperCommand = GripperCommand
        self.action = ActionServer(
            self, GripperCommand, "gripper_cmd", execute_callback=self._execute,
            goal_callback=lambda request: GoalResponse.ACCEPT,
            cancel_callback=lambda handle: CancelResponse.ACCEPT,
            callback_group=ReentrantCallbackGroup())

    def _fill(self, msg, values: dict):
        msg.position = float(values["position"])
        msg.effort = float(values["effort"])
        msg.stalled = bool(values["stalled"])
        msg.reached_goal = bool(values["reached_goal"])
        return msg

    def _values(self, goal) -> dict:
        """GripperCommand's fields now, for ``goal`` (the logic's goal may be a newer one)."""
        v = self.logic.grasp.feedback(self.logic.y)
        v["stalled"], v["reached_goal"] = goal.stalled, goal.reached_goal
        return v

    async def _execute(self, handle):
        """A gripper_cmd goal: start it, publish feedback while the control loop runs it,
        end with its outcome."""
        GC = self._GripperCommand
        cmd = handle.request.command
        with self._lock:
            goal = self.logic.on_gripper_goal(float(cmd.position), float(cmd.max_effort))
            run = _Run(goal)
            if goal.done:
                run.final = self._values(goal)
            else:
                self._runs.append(run)
        canceled = closing = False
        try:
            sent = -FEEDBACK_EVERY
            while not goal.done:
                if self._closing or not self.context.ok():
                    closing = True
                    break
                if handle.is_cancel_requested:
                    with self._lock:
                        if not goal.done:
                            run.final = self._values(goal)
                            self._hold()            # (which preempts the goal)
                            canceled = True
                    break                           # (else it ended meanwhile: as it did)
                if run.samples - sent >= FEEDBACK_EVERY:
                    sent = run.samples
                    with self._lock:
                        values = self._values(goal)
                    handle.publish_feedback(self._fill(GC.Feedback(), values))
                await _NextWake()
        finally:
            with self._lock:
                if run in self._runs:
                    self._runs.remove(run)
                final = run.final or self._values(goal)
        result = self._fill(GC.Result(), final)
        if closing:                         # the node is going: the server may be gone
            try:
                handle.abort()
            except Exception:
                pass
        elif canceled:
            handle.canceled()
        elif goal.reached_goal or goal.stalled:
            handle.succeed()
        else:
            if goal.done and goal.message and not goal.message.startswith("refused"):
                self._log("warn", f"gripper goal aborted: {goal.message}")
            handle.abort()                  # (a refusal the logic has logged already)
        return result

    def _hold(self):
        """Hold the jaws where they are (a cancelled goal, as ros2_controllers' gripper
        action does): a goal to the gap they are at, with no grip force."""
        grasp, y = self.logic.grasp, self.logic.y
        self.logic.on_gripper_goal(grasp.gap(y) if y is not None else grasp.jaws.gap_rest, 0.0)

    def _on_setpoint(self, msg):
        with self._lock:
            self.logic.on_setpoint(msg)

    def _on_grip_force(self, msg):
        with self._lock:
            self.logic.on_grip_force(msg)

    def _ended(self):
        """After a control step (under the lock): what each running goal ended with."""
        for run in self._runs:
            run.samples += 1
            if run.goal.done and run.final is None:
                run.final = self._values(run.goal)

    def destroy_node(self):
        self._closing = True
        self.intake.stop()
        if self.action is not None:
            self.action.destroy()
        return super().destroy_node()

    def _on_params(self, valid, changed):
        """Run-time changes: the law reads its parameters when it uses them; the
        diagnostics timer is rebuilt at its new rate (under the lock: the feedback is
        taken on the intake's thread)."""
        with self._lock:
            self.logic.params.update(valid)
        if "diagnostics_rate" in changed:
            self.destroy_timer(self.diag_timer)
            self.diag_timer = self.create_timer(1.0 / valid["diagnostics_rate"], self._diag)

    def _log(self, level, text):
        self._logic_log(level, text)

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_point_c(self, msg):
        with self._lock:
            out = self.logic.on_point_c(msg, self._now())
            if self._runs:
                self._ended()
        for _, cmd in out:
            self.pub_cmd.publish(cmd)

    def _wake_goals(self):
        """After the samples the intake took: a running goal's task resumes (it waits for
        the executor's next wake)."""
        if self._runs:
            self._wake.trigger()

    def _tick(self):
        with self._lock:
            out = self.logic.on_timer(self._now())
            if self._runs:
                self._ended()
        for _, msg in out:
            self.pub_cmd.publish(msg)

    def _diag(self):
        with self._lock:
            out = self.logic.diagnostics(self._now())
        for _, msg in out:
            self.pub_diag.publish(msg)

    def _on_reset(self, request, response):
        with self._lock:
            response.success, response.message = self.logic.on_reset()
        return response


def main(args=None) -> int:
    return main_for(ControllerRosNode, "controller_node", args)


if __name__ == "__main__":
    sys.exit(main())
