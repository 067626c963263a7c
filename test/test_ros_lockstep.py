"""Lockstep over real ROS 2: exactness against the exported model, stamped and unstamped
commands, timeouts, and the closed loop equal to the in-process one.

Needs ROS 2 Jazzy (rclpy and the message packages); skipped where rclpy is not installed.
The launch test also needs the package built with colcon (``ros2 launch`` finds it).
"""

import math
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip(
    "rclpy", reason="rclpy (ROS 2 Jazzy) is not installed here; these tests run on a ROS "
                    "machine (README: 'Testing the ROS nodes')")

from rclpy.parameter import Parameter  # noqa: E402

from conftest import (launched, lockstep_against_in_process, modal_reference,  # noqa: E402
                      setpoint_steps, wait_for)

from flexgripper import msgs as fmsgs  # noqa: E402

MS = 1_000_000
ROS_DOMAIN = DOMAIN = 78


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Client:
    """A plain rclpy client, none of the project's code: one stamped joint_command per
    point_c sample, with the force sequence it is given; it records what it gets."""

    def __init__(self, context, add, forces, topic="joint_command"):
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        self.node = add(rclpy.create_node("client", namespace="gripper", context=context))
        self.forces, self.topic, self.samples = list(forces), topic, []
        self.JointState, self.Float64MultiArray = JointState, Float64MultiArray
        msg_type = JointState if topic == "joint_command" else Float64MultiArray
        self.pub = self.node.create_publisher(msg_type, topic, QoSProfile(depth=10))
        self.node.create_subscription(PoseStamped, "point_c", self.on_sample,
                                      qos_profile_sensor_data)

    def on_sample(self, msg):
        self.samples.append((stamp_ns(msg), msg.pose.position.x))
        k = len(self.samples) - 1
        if k >= len(self.forces):
            return
        if self.topic == "joint_command":
            cmd = self.JointState()
            cmd.header.stamp = msg.header.stamp
            cmd.name = ["piezo"]
            cmd.effort = [float(self.forces[k])]
        else:
            cmd = self.Float64MultiArray()
            cmd.data = [float(self.forces[k])]
        self.pub.publish(cmd)


def exported_zoh(tmp_path, forces, dt=1e-3):
    """Point C's x at the samples of an exact ZOH simulation of ``flexgripper export``'s
    M, B, K, rest position excluded (conftest.modal_reference)."""
    out = tmp_path / "model.npz"
    subprocess.run([sys.executable, "-m", "flexgripper", "export", "gripper", "-o", str(out)],
                   check=True, capture_output=True)
    d = np.load(out)
    row = d["output_matrix"][list(d["output_names"]).index("C.x")]
    return modal_reference(d["M"], d["K"], d["B"], d["input_matrix"], row, forces, dt)


def bus_lockstep_samples(forces):
    """The sim node's logic in lockstep on the in-process bus, answered by a client that
    sends force k stamped with sample k: [(stamp, x)] of samples 0..N."""
    from flexgripper.standalone import Standalone, sim_parameters

    run = Standalone(params=sim_parameters(overrides={"step_mode": "lockstep",
                                                      "actuators": "ideal"}))
    client = run.bus.node("client", "gripper")
    got = []

    def answer(msg):
        got.append((fmsgs.to_ns(msg.header.stamp), msg.pose.position.x))
        k = len(got) - 1
        if k < len(forces):
            cmd = fmsgs.JointState(name=["piezo"], effort=[float(forces[k])])
            cmd.header.stamp = msg.header.stamp
            client.publish("joint_command", cmd)
    client.subscribe("point_c", answer)
    run.run((len(forces) + 0.5) * 1e-3)
    return got[:len(forces) + 1]


def sim_process(*params):
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN))
    args = [sys.executable, "-m", "flexgripper.ros.sim_node", "--ros-args"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def stop(proc):
    proc.send_signal(signal.SIGINT)
    try:
        return proc.communicate(timeout=10)[0]
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()[0]


def test_lockstep_sim_node_equals_the_exported_model_for_an_independent_client(ros, tmp_path):
    """``sim_node -p step_mode:=lockstep`` as its own process (its force driver ideal), and
    a plain rclpy client answering every sample: the exact ZOH of the exported model,
    stamps 1 ms apart."""
    from flexgripper.mechanism import load_model
    from flexgripper.paths import config_path

    context, add = ros
    forces = np.random.default_rng(11).uniform(0.0, 0.06, 400)
    client = Client(context, add, forces)
    proc = sim_process("step_mode:=lockstep", "actuators:=ideal")   # forces held as sent
    try:
        assert wait_for(lambda: len(client.samples) > len(forces), 60.0), \
            f"{len(client.samples)} samples"
    finally:
        log = stop(proc)
    got = client.samples[:len(forces) + 1]
    stamps = [s for s, _ in got]
    # (before the first command the device steps at rest on timeouts: the client's first
    # sample may be a later one if it joined late)
    assert stamps == [stamps[0] + k * MS for k in range(len(got))], log
    rest = next(o.point for o in load_model(config_path("gripper.yaml")).spec.outputs
                if o.name == "C")[0]
    y = np.array([x for _, x in got]) - rest
    ref = exported_zoh(tmp_path, forces)
    err = np.max(np.abs(y - ref)) / np.max(np.abs(ref))
    print(f"lockstep sim_node vs exported-model ZOH: {len(got)} samples, max error {err:.2e} "
          f"of the peak, stamps {stamps[0]}..{stamps[-1]} ns")
    assert err <= 1e-6, log
    assert "lockstep" in log
    # the same client on the in-process bus: the same samples
    bus = bus_lockstep_samples(forces)
    assert [x for _, x in got] == pytest.approx([x for _, x in bus], rel=0, abs=1e-18)


def test_unstamped_commands_answer_and_timeouts_step_with_the_held_force(ros):
    from flexgripper.ros.sim_node import SimNode

    context, add = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter("step_mode", value="lockstep"), Parameter("lockstep_timeout", value=0.2),
        Parameter("actuators", value="ideal")]))          # the exact device: forces as sent
    client = Client(context, add, [0.03] * 20, topic="force_command")
    assert wait_for(lambda: len(client.samples) >= 21, 20.0)
    assert sim.logic.gate.late == 0
    t0 = time.monotonic()
    assert wait_for(lambda: len(client.samples) >= 26, 10.0)   # now only by timeouts
    elapsed = time.monotonic() - t0
    assert 0.7 < elapsed < 3.0, elapsed                          # 5 x 0.2 s
    assert sim.logic.gate.late >= 5
    assert sim.logic.sim.command.tolist() == [0.03]
    stamps = [s for s, _ in client.samples]
    assert stamps == [stamps[0] + k * MS for k in range(len(stamps))]


def test_stale_and_malformed_stamped_commands_under_rclpy(ros):
    from sensor_msgs.msg import JointState

    from flexgripper.ros.sim_node import SimNode

    context, add = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter("step_mode", value="lockstep"), Parameter("lockstep_timeout", value=5.0),
        Parameter("actuators", value="ideal")]))
    client = Client(context, add, [0.02] * 3)
    assert wait_for(lambda: len(client.samples) == 4, 20.0)
    time.sleep(0.2)
    assert len(client.samples) == 4                             # waits for the 4th answer
    bad = JointState()
    bad.header.stamp.nanosec = 3 * MS
    bad.name, bad.effort = ["nope"], [0.1]
    client.pub.publish(bad)
    assert wait_for(lambda: sim.logic.refused == 1)
    stale = JointState()
    stale.name, stale.effort = ["piezo"], [0.01]                  # stamp 0: sample 0
    client.pub.publish(stale)
    assert wait_for(lambda: sim.logic.gate.stale == 1)
    time.sleep(0.1)
    assert len(client.samples) == 4 and sim.logic.sim.command.tolist() == [0.01]


def test_a_reset_under_rclpy_keeps_the_clock_running(ros):
    """``~/reset`` in lockstep while a client answers every sample: /clock never runs back,
    the samples stay exactly one period apart across the reset (one timeline), the first
    after it is at rest, and the answer in flight for the sample before it is not refused
    as ahead of the newest sample."""
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import Trigger

    from flexgripper.ros.sim_node import SimNode

    context, add = ros
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter("step_mode", value="lockstep"), Parameter("lockstep_timeout", value=5.0),
        Parameter("actuators", value="ideal")]))
    client = Client(context, add, [0.05] * 400)
    clock = []
    client.node.create_subscription(
        Clock, "/clock", lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec), 10)
    assert wait_for(lambda: len(client.samples) > 60, 30.0)
    service = client.node.create_client(Trigger, "/gripper/gripper_sim/reset")
    assert service.wait_for_service(timeout_sec=5.0)
    future = service.call_async(Trigger.Request())
    assert wait_for(future.done) and future.result().success
    n = len(client.samples)
    assert wait_for(lambda: len(client.samples) > n + 60, 30.0)
    stamps = [s for s, _ in client.samples]
    assert stamps == [stamps[0] + k * MS for k in range(len(stamps))]
    assert all(b >= a for a, b in zip(clock, clock[1:])), "/clock ran back"
    rest = sim.logic.rest["C"][0]
    xs = np.array([x for _, x in client.samples]) - rest
    # at rest after the reset: no modal motion (the answer in flight may already hold its
    # force, whose static share of the modes above the cut-off shows at once)
    first = next(k for k in range(1, len(xs)) if abs(xs[k]) < 0.01 * abs(xs[k - 1]))
    assert first > 60 and xs[first - 1] > 1e-7                    # (0.05 N held before it)
    assert sim.logic.refused == 0 and sim.logic.gate.stale <= 1


def test_ros_lockstep_loop_equals_the_in_process_loop(ros):
    """Sim node (lockstep) and controller node (use_sim_time, stamped commands) over rclpy:
    every sample equals ``flexgripper run``'s in-process loop to round-off, for the same
    setpoint instants (those at which the controller adopted each setpoint)."""
    stamps, ros_y, ref_y, _, rest = lockstep_against_in_process(
        ros, {"command_topic": "joint_command"}, {}, controller={"command_topic": "joint_command"})
    assert np.max(np.abs(ros_y - ref_y)) <= 1e-12 * np.max(np.abs(ref_y - rest))
    peak = np.max(ros_y - rest)
    assert peak <= 40e-6 * 1.02                       # <= 2 % overshoot on the 20 um steps


@pytest.mark.skipif(shutil.which("ros2") is None, reason="the ros2 command is not on PATH")
def test_the_readme_launch_closes_the_loop_at_1khz(tmp_path):
    """``ros2 launch flexgripper gripper.launch.py controller:=true`` (lockstep by default),
    three setpoints, then ``flexgripper analyze`` on the bag: the step targets."""
    import json

    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN + 1))
    bag = tmp_path / "bag"
    with launched("controller:=true", f"bag:={bag}", env=env) as launch:
        steps = setpoint_steps(env, hold=0.05)
        assert steps.returncode == 0, steps.stderr
    out = launch.output
    res = subprocess.run([sys.executable, "-m", "flexgripper", "analyze", str(bag), "--json",
                          "--resimulate"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr + out
    a = json.loads(res.stdout)
    assert len(a["steps"]) == 3, a["steps"]
    # a setpoint (Float64, unstamped) is dated by its publication; the controller adopts it
    # when it arrives, a few samples later on a loaded machine. The loop's own settling is
    # counted from the first command that moved (the shaped reference starts at once).
    from flexgripper.recording import BagReader

    cmds = [(stamp_ns(m.msg) * 1e-9, float(m.msg.effort[0]))
            for m in BagReader(bag).messages("/gripper/joint_command")]
    t0 = cmds[0][0]
    for s in a["steps"]:
        assert s.get("overshoot") is not None and s["overshoot"] <= 2.0, s      # [%]
        t_step = s["time"] + t0
        # (at rest the loop on the sensor's noise moves the force by ~1e-6 N a sample; the
        # shaped feedforward of a 20 um step by ~2e-3 N)
        moved = next(t for (t, f), (_, g) in zip(cmds[1:], cmds)
                     if t > t_step and abs(f - g) > 1e-4)
        lag = moved - t_step
        assert s["settling_time"] is not None, (s, lag, a["timing"], a["notes"])
        assert 0 <= lag < 0.02 and s["settling_time"] - lag <= 0.010 + 1e-9, (s, lag)
    assert 0.1 < a["device"]["peak_stress_ratio"] < 1.0 and not a["device"]["yielded"]
    assert a["timing"]["gaps"] == 0 and math.isclose(a["timing"]["period_mean"], 1e-3)
    assert a["timing"]["step_mode"] == "lockstep" and a["timing"]["late_commands"] == 0
    # the device's own settings from device_description, and its samples are the model's
    # exact response to the recorded (stamped) commands
    r = a["resimulation"]
    assert "the recording's parameters" in r["engine"]
    assert r["max_difference_of_peak"] < 1e-9, r
