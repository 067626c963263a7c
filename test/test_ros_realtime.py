"""The closed loop over real ROS 2 in real time (``step_mode:=elapsed``): the controller
takes the newest sample only, and its feedback, designed for the launch file's loop_delay,
keeps the loop stable through the transport's delay (the sampled design alone went to 8-15
times the yield stress here).

Needs ROS 2 Jazzy (rclpy and the message packages) and the package built with colcon;
skipped where rclpy is not installed.
"""

import json
import os
import shutil
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip(
    "rclpy", reason="rclpy (ROS 2 Jazzy) is not installed here; these tests run on a ROS "
                    "machine (README: 'Testing the ROS nodes')")

from rclpy.parameter import Parameter  # noqa: E402

from conftest import launched, setpoint_steps, wait_for  # noqa: E402

ROS_DOMAIN = DOMAIN = 81


def test_high_rate_subscriptions_are_served_off_the_executor():
    """flexgripper.ros.intake: the subscription is the node's own, in a callback group the
    executor never runs; every message reaches its callback in order on the intake's own
    thread; a callback's exception ends the executor's spin as its own callback's would; on
    simulated time the executor serves the subscription as usual."""
    import threading

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64

    from flexgripper.ros.intake import Intake

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ROS_DOMAIN)
    try:
        node = rclpy.create_node("intake_test", context=context)
        talker = rclpy.create_node("intake_talker", context=context)
        got, threads = [], set()

        def take(msg):
            if msg.data < 0:
                raise RuntimeError("a bad sample")
            got.append(msg.data)
            threads.add(threading.current_thread().name)
        intake = Intake(node, "test_intake")
        sub = intake.subscribe(Float64, "x", take, QoSProfile(depth=1000))
        assert intake.served and sub in node.subscriptions
        assert not sub.callback_group.can_execute(sub)
        intake.start()
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        pub = talker.create_publisher(Float64, "x", 1000)
        assert wait_for(lambda: pub.get_subscription_count() == 1)
        for i in range(200):
            pub.publish(Float64(data=float(i)))
        assert wait_for(lambda: len(got) == 200)
        assert got == [float(i) for i in range(200)] and threads == {"test_intake"}
        pub.publish(Float64(data=-1.0))
        end = time.monotonic() + 5.0
        with pytest.raises(RuntimeError, match="a bad sample"):
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
        intake.stop()
        assert not intake._thread.is_alive()
        on_sim_time = rclpy.create_node("intake_sim_time", context=context,
                                        parameter_overrides=[
                                            Parameter("use_sim_time", value=True)])
        other = Intake(on_sim_time)
        sub = other.subscribe(Float64, "x", got.append, QoSProfile(depth=10))
        assert not other.served and sub.callback_group is on_sim_time.default_callback_group
        executor.shutdown()
    finally:
        rclpy.try_shutdown(context=context)


def test_the_controller_takes_the_newest_sample_only(ros):
    from flexgripper.ros.controller_node import ControllerRosNode

    context, add = ros
    ctrl = add(ControllerRosNode(context=context))
    feedback = [s for s in ctrl.subscriptions if s.topic_name.endswith("/point_c_measured")]
    assert len(feedback) == 1 and feedback[0].qos_profile.depth == 1


@pytest.mark.skipif(shutil.which("ros2") is None, reason="the ros2 command is not on PATH")
def test_the_launch_in_real_time_keeps_the_loop_stable(tmp_path):
    """``ros2 launch flexgripper gripper.launch.py controller:=true step_mode:=elapsed``,
    setpoints 20, 40, 20 um 0.4 s apart, then ``flexgripper analyze`` on the bag: the loop
    stays stable and below yield through the transport's delays, with the launch's
    loop_delay (3 ms)."""
    from flexgripper.nodes import diag
    from flexgripper.recording import BagReader

    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN + 1))
    bag = tmp_path / "bag"
    with launched("controller:=true", "step_mode:=elapsed", f"bag:={bag}", env=env) as launch:
        steps = setpoint_steps(env, hold=0.4)
        assert steps.returncode == 0, steps.stderr
    res = subprocess.run([sys.executable, "-m", "flexgripper", "analyze", str(bag), "--json"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr + launch.output
    a = json.loads(res.stdout)
    assert [round(s["to"] * 1e6) for s in a["steps"]] == [20, 40, 20], a["steps"]
    # With the commands, the feedback and the recording taken off the executors
    # (flexgripper.ros.intake) the device keeps its 1 kHz on two cores: overruns under 1 %,
    # overshoots of 0.05-28 %, settled in 20-215 ms, steady errors under 0.02 % were
    # measured. With each message a wake of the executor, the nodes took the whole machine:
    # the device published every 1.1-2 ms (13-16 % of the ticks late), overshoots of
    # 4-103 %, steady errors of up to 13 % after 0.4 s. The sampled design there swung
    # between the force limits: overshoots in the thousands of %, 8-15 times the yield
    # stress, a saturated command nearly every sample.
    timing = a["timing"]
    assert timing["overruns"] < 0.05 * timing["point_c_samples"], timing
    assert timing["period_mean"] < 1.05e-3, timing
    for s in a["steps"]:
        assert s["overshoot"] is not None and s["overshoot"] < 60.0, s        # [%]
        assert s["settling_time"] is not None, s                  # (within the hold)
        assert abs(s["steady_state_error"]) < 1.0, s
    assert a["device"]["peak_stress_ratio"] < 0.5 and not a["device"]["yielded"]
    assert a["controller"]["saturation_events"] < 50
    assert a["timing"]["step_mode"] == "elapsed"
    reports = [values for m in BagReader(bag).messages("/gripper/diagnostics")
               for name, values, _ in diag.read(m.msg) if name.startswith("gripper_controller")]
    assert reports and {float(v["loop_delay"]) for v in reports} == {0.003}
    ages = [float(v["sample_age_mean"]) for v in reports if float(v["sample_age_max"]) > 0]
    assert ages and 0.0 < min(ages) and max(ages) < 0.05
