"""The rclpy nodes for real: command in, joint states and point C out, reset, bad input.

Needs ROS 2 Jazzy (rclpy and the message packages); skipped where rclpy is not installed.
On a Jazzy machine: ``source /opt/ros/jazzy/setup.bash && python3 -m pytest test``.
"""

import math
import time

import numpy as np
import pytest

rclpy = pytest.importorskip(
    "rclpy", reason="rclpy (ROS 2 Jazzy) is not installed here; these tests run on a ROS "
                    "machine (README: 'Testing the ROS nodes')")

from rclpy.parameter import Parameter  # noqa: E402

from flexgripper.mechanism import load_model, static_response  # noqa: E402
from flexgripper.paths import config_path  # noqa: E402

from conftest import wait_for  # noqa: E402


def probe(context, add):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from flexgripper.ros.common import qos_for

    node = add(rclpy.create_node("probe", namespace="gripper", context=context))
    got = {"js": [], "pc": [], "diag": []}
    node.create_subscription(JointState, "joint_states", got["js"].append,
                             qos_for("joint_states"))
    node.create_subscription(PoseStamped, "point_c", got["pc"].append, qos_for("point_c"))
    node.create_subscription(DiagnosticArray, "diagnostics", got["diag"].append,
                             qos_for("diagnostics"))
    pub = node.create_publisher(Float64MultiArray, "force_command", qos_for("force_command"))
    return node, got, pub


def test_sim_node_command_in_state_out_reset_and_bad_commands(ros):
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from flexgripper.ros.sim_node import SimNode

    context, add = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter("actuators", value="ideal")]))             # the forces held as sent
    node, got, pub = probe(context, add)
    assert wait_for(lambda: len(got["pc"]) > 10)
    js = got["js"][-1]
    model = load_model(config_path("gripper.yaml"))
    assert list(js.name) == [f"{h.name}_{a}" for h in model.hinges
                             for a in ("x", "y", "theta")] + ["piezo"]
    assert got["pc"][-1].header.frame_id == "gripper_base"

    msg = Float64MultiArray()
    msg.data = [0.05]
    pub.publish(msg)
    rest = next(o.point for o in model.spec.outputs if o.name == "C")
    target = static_response(model, [0.05]).outputs["C"][0]
    # damping 1 %: ~0.3 s to settle within 1 %
    assert wait_for(lambda: len(got["pc"]) > 0 and abs(got["pc"][-1].pose.position.x - rest[0]
                                                         - target) < 0.02 * target, 5.0)

    bad = Float64MultiArray()
    bad.data = [math.nan]
    for _ in range(5):
        pub.publish(bad)
    wrong = Float64MultiArray()
    wrong.data = [0.1, 0.2]
    pub.publish(wrong)
    wait_for(lambda: sim.logic.refused >= 6)
    assert sim.logic.refused == 6, sim.logic.refused
    assert sim.logic.sim.command.tolist() == [0.05]          # the last valid command stays

    client = node.create_client(Trigger, "/gripper/gripper_sim/reset")
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    assert wait_for(future.done)
    assert future.result().success
    n = len(got["diag"])
    assert wait_for(lambda: len(got["diag"]) > n, 8.0)
    act = next(s for s in got["diag"][-1].status if s.name.endswith("actuator"))
    assert {kv.key: kv.value for kv in act.values}["refused_commands"] == "6"


def test_sim_node_refuses_bad_parameters(ros):
    from flexgripper.ros.sim_node import SimNode

    context, add = ros
    sim = add(SimNode(context=context))
    result = sim.set_parameters([Parameter("publish_rate", Parameter.Type.DOUBLE, 0.0)])[0]
    assert not result.successful
    ok = sim.set_parameters([Parameter("publish_rate", Parameter.Type.DOUBLE, 500.0)])[0]
    assert ok.successful and sim.logic.period == pytest.approx(2e-3)
    ro = sim.set_parameters([Parameter("mechanism", Parameter.Type.STRING, "x.yaml")])[0]
    assert not ro.successful                                   # read-only: needs a restart


def test_recorder_node_writes_a_bag_we_and_rosbags_read(ros, tmp_path):
    from flexgripper.recording import BagReader
    from flexgripper.ros.recorder_node import RecorderRosNode
    from flexgripper.ros.sim_node import SimNode

    context, add = ros
    bag = tmp_path / "ros_bag"
    rec = add(RecorderRosNode(context=context,
                              parameter_overrides=[Parameter("bag", Parameter.Type.STRING,
                                                             str(bag))]))
    add(SimNode(context=context))
    time.sleep(1.0)
    rec.close()
    summary = BagReader(bag).summary()
    counts = {name: t.count for name, t in summary.topics.items()}
    assert counts["/gripper/point_c"] > 100
    assert counts["/gripper/joint_states"] > 100
    assert BagReader(bag).run_metadata()["mechanism"].startswith("#")


def test_controller_node_positions_point_c_and_refuses_impossible_setpoints(ros):
    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import Float64

    from flexgripper.ros.common import qos_for
    from flexgripper.ros.controller_node import ControllerRosNode
    from flexgripper.ros.sim_node import SimNode

    context, add = ros
    # 200 Hz, one period per tick: a loop these Python nodes close in one process on a
    # small machine (at 1 kHz their replies come later than a period; see the README)
    add(SimNode(context=context, parameter_overrides=[
        Parameter("publish_rate", value=200.0), Parameter("step_mode", value="fixed")]))
    ctrl = add(ControllerRosNode(context=context, parameter_overrides=[
        Parameter("control_rate", value=200.0), Parameter("settling_time", value=0.04)]))
    node = add(rclpy.create_node("probe2", namespace="gripper", context=context))
    got = []
    node.create_subscription(PoseStamped, "point_c", got.append, qos_for("point_c"))
    pub = node.create_publisher(Float64, "setpoint", qos_for("setpoint"))
    model = load_model(config_path("gripper.yaml"))
    rest = next(o.point for o in model.spec.outputs if o.name == "C")
    assert wait_for(lambda: len(got) > 20)
    sp = Float64()
    sp.data = 20e-6
    pub.publish(sp)
    def settled():                         # the last 20 samples (0.1 s) in the 2 % band
        return len(got) > 20 and all(abs(g.pose.position.x - rest[0] - 20e-6) < 0.02 * 20e-6
                                     for g in got[-20:])
    assert wait_for(settled, 15.0)
    time.sleep(0.5)
    assert settled()                       # and it stays there: the loop is stable
    far = Float64()
    far.data = 1e-3                        # needs 1.4 N: beyond the piezo and the yield
    pub.publish(far)
    assert wait_for(lambda: ctrl.logic.refused == 1)
    assert ctrl.logic.setpoint == 20e-6
    # run-time changes take effect: a lower yield fraction refuses a setpoint it allowed,
    # and the diagnostics timer follows its new rate
    assert ctrl.set_parameters([Parameter("yield_fraction", value=0.1)])[0].successful
    again = Float64()
    again.data = 30e-6                     # 0.043 N: allowed at 0.8 of yield, not at 0.1
    pub.publish(again)
    assert wait_for(lambda: ctrl.logic.refused == 2)
    assert ctrl.set_parameters([Parameter("diagnostics_rate", value=5.0)])[0].successful
    assert ctrl.diag_timer.timer_period_ns == 200_000_000


@pytest.mark.parametrize("mechanism, sim", [("gripper", {}), ("gripper", {"sensors": "ideal"}),
                                            ("gripper_piezo", {})])
def test_the_sample_as_bytes_is_rclpys_serialisation_of_the_messages(mechanism, sim):
    """flexgripper.ros.sample_bytes against the message path: two devices given the same
    commands at the same jittered instants, one publishing its sample as packed CDR bytes,
    the other as rclpy messages that rclpy serialises: the same bytes on every topic at
    every tick (sensors modelled or ideal, a force actuator or a piezo stack); a device in
    lockstep is not served."""
    from rclpy.serialization import serialize_message

    from flexgripper.nodes.device import DeviceNode
    from flexgripper.nodes.params import SIM_PARAMS, validate
    from flexgripper.ros.common import ros_msgs
    from flexgripper.ros.sample_bytes import SampleBytes

    model = load_model(config_path(f"{mechanism}.yaml"))
    params = validate(sim, SIM_PARAMS)
    a, b = (DeviceNode(model, params, ros_msgs(), log=lambda *_: None,
                       clock_mode="external", reuse_messages=True) for _ in range(2))
    tick = SampleBytes(a).tick
    assert tick is not None
    command = "voltage_command" if model.stacks else "force_command"
    rng = np.random.default_rng(5)
    now, topics = 0, set()
    for k in range(300):
        now += int(1e6 + rng.integers(-2e5, 2e5))
        if k % 50 == 10:
            level = [float(rng.uniform(0.0, 60.0 if model.stacks else 0.05))]
            for dev in (a, b):
                dev.command_values(level, command, now - 1000)
        got = tick(now)
        want = [(t, serialize_message(m)) for t, m in b.on_timer(now)]
        assert [t for t, _ in got] == [t for t, _ in want]
        for (topic, data), (_, ref) in zip(got, want):
            assert data == ref, (k, topic)
        topics.update(t for t, _ in got)
    assert {"joint_states", "point_c", "point_c_measured"} <= topics
    assert ("strain" in topics) == bool(a.measured.instruments.gauge_names)
    assert np.array_equal(a.sim.z, b.sim.z)
    lockstep = DeviceNode(model, validate({"step_mode": "lockstep"}, SIM_PARAMS), ros_msgs(),
                          log=lambda *_: None, clock_mode="simulated")
    assert SampleBytes(lockstep).tick is None
