"""``ros2 run flexgripper sim_node``: the virtual gripper on ROS 2 (a thin rclpy adapter).

Subscribes ``force_command`` (std_msgs/Float64MultiArray [N]) and ``joint_command``
(sensor_msgs/JointState: actuator names, effort [N], stamped with the sample answered), or
for a mechanism of piezo stacks ``voltage_command`` (std_msgs/Float64MultiArray [V]);
publishes ``joint_states`` (sensor_msgs/JointState), ``point_c`` (geometry_msgs/PoseStamped,
frame ``gripper_base``) at ``publish_rate``, ``markers`` (visualization_msgs/MarkerArray) at
``marker_rate``, ``diagnostics`` (diagnostic_msgs/DiagnosticArray) at ``diagnostics_rate``,
``device_description`` (std_msgs/String, latched) once and, with its own clock
(``step_mode`` fixed or lockstep, or ``real_time_factor`` != 1), ``/clock``
(rosgraph_msgs/Clock); serves ``~/reset`` (std_srvs/Trigger). A mechanism with jaws has
an object to grip: ``~/place_object``, ``~/release_object`` and ``~/remove_object``
(std_srvs/Trigger), ``object_pull`` (geometry_msgs/WrenchStamped) in and, while an object is
placed, ``contact_<jaw>`` (geometry_msgs/WrenchStamped, one per jaw) and ``object_pose``
(geometry_msgs/PoseStamped) with every sample (``flexgripper.nodes.gripping``).

In lockstep a sample follows the command that answers the last one at once, from the
command's callback; a wall-clock timer publishes the first sample and steps on a timeout;
markers and diagnostics keep their wall-clock rates (stamped with the newest sample).
Everything else — the physics, the messages' content, the handling of bad commands — is
``flexgripper.nodes.device.DeviceNode``, tested without ROS.
"""

from __future__ import annotations

import gc
import sys
import threading
import time

from rclpy.node import Node
from std_srvs.srv import Trigger

from ..errors import InputError
from ..mechanism import load_model
from ..nodes.device import DeviceNode
from ..nodes.params import SIM_PARAMS
from ..nodes.topics import NAMESPACE, SIM_NODE, contact_topic
from ..paths import resolve_mechanism
from .common import declare, logic_log, main_for, on_set_guard, qos_for, ros_msgs, topic_class
from .intake import Intake
from .sample_bytes import SampleBytes
from .ticker import Ticker

__all__ = ["SimNode", "main"]

_PUBLISHED = ("joint_states", "point_c", "markers", "diagnostics", "device_description")


class SimNode(Node):
    def __init__(self, **kwargs):
        super().__init__(SIM_NODE, namespace=kwargs.pop("namespace", NAMESPACE), **kwargs)
        self._logic_log = logic_log(self)
        params = declare(self, SIM_PARAMS)
        step_mode = params["step_mode"]
        own_clock = params["real_time_factor"] != 1.0 or step_mode != "elapsed"
        if own_clock and self.get_parameter("use_sim_time").value:
            raise InputError([(f"step_mode: {step_mode}" if step_mode != "elapsed" else
                               "real_time_factor: != 1")
                              + " makes this node publish /clock; it cannot also follow "
                              "/clock (use_sim_time: true)"])
        path = resolve_mechanism(params["mechanism"] or "gripper")
        self.model = load_model(path)
        self.logic = DeviceNode(self.model, params, ros_msgs(), log=self._log,
                                clock_mode="simulated" if own_clock else "external",
                                reuse_messages=True)
        self.lockstep = self.logic.gate is not None
        # the sample as CDR bytes where it can be (flexgripper.ros.sample_bytes): filling
        # and converting rclpy messages was most of a tick
        self._sample_bytes = SampleBytes(self.logic).tick
        self._lock = threading.Lock()       # the tick thread and the executor's callbacks
        self.ticker = None
        self._jobs = []
        # the tick thread gets the interpreter within 0.2 ms of its deadline, not 5 ms
        sys.setswitchinterval(min(sys.getswitchinterval(), 2e-4))
        grip = self.logic.grip             # an object between the jaws (None: no jaws)
        published = _PUBLISHED + self.logic.measured.topics + (("/clock",) if own_clock else ())
        if grip is not None:
            published += tuple(contact_topic(j.name) for j in self.model.spec.jaws) + \
                ("object_pose",)
        self.pubs = {name: self.create_publisher(topic_class(name), name, qos_for(name))
                     for name in published}
        # the commands, at the loop's rate, on a thread of their own (flexgripper.ros.intake:
        # a wake of the executor per command took half of a core); in lockstep the executor
        # keeps them, the answers pacing the loop
        self.intake = Intake(self, "commands", served=not self.lockstep)
        for topic, handler in (("force_command", self.logic.on_force_command),
                               ("joint_command", self.logic.on_joint_command),
                               ("voltage_command", self.logic.on_voltage_command)):
            self.intake.subscribe(topic_class(topic), topic, self._command(handler),
                                  qos_for(topic))
        self.create_service(Trigger, "~/reset", self._locked(self._on_reset))
        if grip is not None:
            for name, handler in (("place_object", grip.on_place),
                                  ("release_object", grip.on_release),
                                  ("remove_object", grip.on_remove)):
                self.create_service(Trigger, f"~/{name}", self._locked(self._trigger(handler)))
            self.create_subscription(topic_class("object_pull"), "object_pull",
                                     self._locked(grip.on_pull), qos_for("object_pull"))
        self._publish(self.logic.description(str(path)))
        self.timers_ = []
        self._start_timers(params)
        on_set_guard(self, SIM_PARAMS, self._on_params)
        # everything built so far lives as long as the node: keep it out of the garbage
        # collector's passes, which otherwise walk it all and stall a tick for milliseconds
        gc.collect()
        gc.freeze()
        self.intake.start()
        self.get_logger().info(
            f"{self.model.spec.name} from {path}: {self.model.ndof} dofs, "
            f"{self.logic.engine.size} modes integrated, first mode "
            f"{self.model.frequencies[0]:.1f} Hz; " + self._pace(params))

    @staticmethod
    def _pace(params) -> str:
        rate = f"{params['publish_rate']:g} Hz"
        if params["step_mode"] == "lockstep":
            return (f"lockstep at {rate} in simulated time on /clock: a sample per answered "
                    f"command (timeout {params['lockstep_timeout']:g} s)")
        if params["step_mode"] == "fixed":
            return f"publishing at {rate}, one period per tick, simulated time on /clock"
        if params["real_time_factor"] != 1.0:
            return f"publishing at {rate}, real-time factor {params['real_time_factor']:g} " \
                   f"on /clock"
        return f"publishing at {rate}"

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _log(self, level, text):
        self._logic_log(level, text)

    def _publish(self, items):
        if not self.context.ok():          # shutting down (SIGINT/SIGTERM)
            return
        for topic, msg in items:
            self.pubs[topic].publish(msg)

    def _locked(self, fn):
        def call(*args):
            with self._lock:
                return fn(*args)
        return call

    def _command(self, handler):
        if self.lockstep:
            def on_command(msg):
                handler(msg)
                self._publish(self.logic.lockstep_poll())
        else:
            def on_command(msg):
                handler(msg, self._now())
        return self._locked(on_command)

    def _emit(self, produce):
        """A callback publishing what ``produce(now)`` returns, under the lock."""
        return self._locked(lambda: self._publish(produce(self._now())))

    def _start_timers(self, params):
        for t in self.timers_:
            self.destroy_timer(t)
        self.timers_ = []
        if self.ticker is not None:
            self.ticker.stop()
            self.ticker = None
        jobs = [(params["marker_rate"], self.logic.markers),
                (params["diagnostics_rate"], self.logic.diagnostics)]
        if self.lockstep:                  # the first sample, and the timeouts
            poll = min(0.01, params["lockstep_timeout"] / 4)
            self.timers_.append(self.create_timer(poll, self._emit(
                lambda now: self.logic.lockstep_poll())))
            self.timers_ += [self.create_timer(1.0 / rate, self._emit(fn))
                             for rate, fn in jobs if rate > 0]
            return
        # the markers and diagnostics come from the tick thread too: an rclpy timer's wake
        # holds the interpreter long enough to delay ticks (1.4 % of them by > 0.5 ms)
        speed = params["real_time_factor"] if params["step_mode"] == "fixed" else 1.0
        self._jobs = [[time.monotonic(), 1.0 / rate, fn] for rate, fn in jobs if rate > 0]
        self.ticker = Ticker(1.0 / (params["publish_rate"] * speed), self._tick, self._lock,
                             priority=params["realtime_priority"], log=self._log).start()

    def _tick(self):                       # on the tick thread, under the lock
        try:
            now = self._now()
            fast, grip = self._sample_bytes, self.logic.grip
            if fast is not None and (grip is None or not self.logic.sim.placed):
                out = fast(now)
            else:
                out = self.logic.on_timer(now)
            mono = time.monotonic()
            for job in self._jobs:         # [due, period, produce]
                if mono >= job[0]:
                    job[0] = max(job[0] + job[1], mono)
                    out += job[2](now)
            self._publish(out)
        except Exception:                  # the context went down between check and publish
            if self.context.ok():
                raise
            self.ticker.stop()

    def _on_params(self, valid, changed):
        with self._lock:
            self.logic.reconfigure(valid)
            self._sample_bytes = SampleBytes(self.logic).tick
        if {"publish_rate", "marker_rate", "diagnostics_rate", "lockstep_timeout"} & set(changed):
            self._start_timers(valid)

    def destroy_node(self):
        self.intake.stop()
        if self.ticker is not None:
            self.ticker.stop()
        return super().destroy_node()

    def _on_reset(self, request, response):       # (under the lock)
        response.success, response.message = self.logic.on_reset()
        self._publish(self.logic.diagnostics(self._now()))   # the reset, in a recording
        self.get_logger().info(response.message)
        return response

    def _trigger(self, handler):
        """A std_srvs/Trigger service of ``handler() -> (success, message)`` (under the
        lock), logged."""
        def serve(request, response):
            response.success, response.message = handler()
            self._log("info" if response.success else "warn", response.message)
            return response
        return serve


def main(args=None) -> int:
    return main_for(SimNode, "sim_node", args)


if __name__ == "__main__":
    sys.exit(main())
