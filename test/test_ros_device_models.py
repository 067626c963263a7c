"""The device's models over rclpy. The piezo gripper: the sim node takes volts on
voltage_command and refuses forces, publishes the stack's force as the actuator's effort,
and the compensated closed loop in lockstep is the in-process run's to round-off. The
disturbances: a floor and a drift set as ROS parameters reach the samples and diagnostics.

Needs ROS 2 Jazzy (rclpy and the message packages); skipped where rclpy is not installed.
"""

import math

import numpy as np
import pytest

rclpy = pytest.importorskip(
    "rclpy", reason="rclpy (ROS 2 Jazzy) is not installed here; these tests run on a ROS "
                    "machine (README: 'Testing the ROS nodes')")

from rclpy.parameter import Parameter  # noqa: E402

from flexgripper.mechanism import load_model  # noqa: E402
from flexgripper.paths import config_path  # noqa: E402

from conftest import MS, lockstep_against_in_process, wait_for  # noqa: E402

ROS_DOMAIN = 81
PIEZO = str(config_path("gripper_piezo.yaml"))
TF = str(config_path("identified_tf_piezo.yaml"))


def test_sim_node_takes_volts_and_publishes_the_stacks_force(ros):
    """50 V on voltage_command: at rest the effort is the mechanism's stiffness at the stack
    times its travel (force balance), the stack's state the hysteresis' ascending branch at
    the voltage held, creeping by under 2 %; a force_command is refused."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from flexgripper.ros.common import qos_for
    from flexgripper.ros.sim_node import SimNode

    context, add = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter("mechanism", value=PIEZO), Parameter("sensors", value="ideal")]))
    probe = add(rclpy.create_node("probe", namespace="gripper", context=context))
    got = []
    probe.create_subscription(JointState, "joint_states", got.append, qos_for("joint_states"))
    volts = probe.create_publisher(Float64MultiArray, "voltage_command",
                                   qos_for("voltage_command"))
    forces = probe.create_publisher(Float64MultiArray, "force_command",
                                    qos_for("force_command"))
    assert wait_for(lambda: len(got) > 10)
    volts.publish(Float64MultiArray(data=[50.0]))
    assert wait_for(lambda: sim.logic.stacks.voltages[0] != 0.0, 5.0)
    n = len(got)
    assert wait_for(lambda: len(got) > n + 300, 10.0)     # 0.3 s: the 7.9 kHz mode rests
    force = load_model(config_path("gripper.yaml"))
    b = force.actuator_matrix[:, 0]
    k_m = 1.0 / (b @ np.linalg.solve(force.K, b))
    # (the stack 4000 times stiffer: a residue of 1e-6 of its travel, 0.4 %); over the last
    # 50 samples, as the creep's effective voltage, held step by step, keeps the modes
    # ringing by about 0.1 % (0.6 % after a tick the machine delayed by tens of ms)
    ratio = np.mean([m.effort[-1] / (k_m * m.position[-1]) for m in got[-50:]])
    assert ratio == pytest.approx(1.0, rel=5e-3)
    stack = sim.logic.stacks.stacks[0]
    v = sim.logic.stacks.voltages[0]                       # (on the DAC's levels)
    assert abs(v - 50.0) < 1e-3
    assert stack.h == pytest.approx(stack.spec.hysteresis_model().major_loop(
        v, 0.0, 100.0, True), rel=1e-12)                   # rest is the loop's bottom
    assert 1.0 < stack.effective / stack.h < 1.02          # a few decades of creep at most
    forces.publish(Float64MultiArray(data=[0.01]))
    assert wait_for(lambda: sim.logic.refused == 1, 5.0)


def test_the_compensated_piezo_loop_in_lockstep_is_the_in_process_run(ros):
    """The controller node on voltage_command with the inverse PI model and the sim node
    in lockstep, sensors, DAC, hysteresis and creep modelled: every sample equals the
    in-process run's with the same setpoint instants, and each step settles."""
    stamps, a, b, adopted, rest = lockstep_against_in_process(
        ros, {"mechanism": PIEZO, "tf_file": TF, "command_topic": "voltage_command"},
        {"mechanism": PIEZO}, mechanism=PIEZO, controller={"tf_file": TF})
    assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b - rest))
    ros_y = dict(zip(stamps, a))
    for (stamp, value), end in zip(adopted, [s for s, _ in adopted[1:]] + [0.16e9]):
        held = [ros_y[s] - rest for s in stamps if stamp + 20 * MS <= s < end]
        assert abs(np.mean(held) - value) < 0.01 * 20e-6


def test_sim_node_on_a_vibrating_floor_warming_up(ros):
    """floor VC-A and a 2 K step as ROS parameters: point C moves with no command, by the
    thermal offset the diagnostics report plus the floor's share (nanometres), and the
    disturbances status names both."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped

    from flexgripper.ros.common import qos_for
    from flexgripper.ros.sim_node import SimNode

    context, add = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter("floor", value="VC-A"), Parameter("temperature_step", value=2.0),
        Parameter("temperature_time_constant", value=0.5), Parameter("diagnostics_rate",
                                                                     value=5.0)]))
    probe = add(rclpy.create_node("probe", namespace="gripper", context=context))
    pc, dg = [], []
    probe.create_subscription(PoseStamped, "point_c", pc.append, qos_for("point_c"))
    probe.create_subscription(DiagnosticArray, "diagnostics", dg.append, qos_for("diagnostics"))

    def status():
        for arr in dg[::-1]:
            for s in arr.status:
                if s.name.endswith("disturbances"):
                    return s
    assert wait_for(lambda: status() is not None and len(pc) > 500, 20.0)
    st = status()
    values = {kv.key: float(kv.value) for kv in st.values}
    assert "floor VC-A" in st.message and "temperature" in st.message
    assert 0.0 < values["temperature_change"] <= 2.0
    assert values["floor_rms_acceleration"] > 0.01
    model = load_model(config_path("gripper.yaml"))
    base = next(b for b in model.spec.bodies if b.grounded)
    rest = model.spec.outputs[0].point
    with sim._lock:                      # the device's own time and sample, together
        t = sim.logic.sim.time
        y = sim.logic.state_messages(0)[1].pose.position.y
    want = 23.6e-6 * 2.0 * -math.expm1(-t / 0.5) * (rest[1] - base.centroid[1])
    assert want > 0.1e-6                                 # warming: C rises, 0.22 um/K
    assert abs(y - rest[1] - want) < 5e-9                # + the floor's nanometres
    assert pc[-1].pose.position.y - rest[1] > 0.5 * want
