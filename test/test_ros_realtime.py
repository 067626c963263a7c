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

import pytest

rclpy = pytest.importorskip(
    "rclpy", reason="rclpy (ROS 2 Jazzy) is not installed here; these tests run on a ROS "
                    "machine (README: 'Testing the ROS nodes')")

from conftest import launched, setpoint_steps  # noqa: E402

ROS_DOMAIN = DOMAIN = 81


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
    # Stable, not good: on two cores the three nodes take the whole machine, the device
    # publishes every 1.2-2 ms and a sample's command comes 1-7 ms after it, so overshoots
    # of 4-103 % and steady errors of up to 13 % after 0.4 s were measured. The sampled
    # design there swung between the force limits: overshoots in the thousands of %,
    # 8-15 times the yield stress, a saturated command nearly every sample.
    for s in a["steps"]:
        assert s["overshoot"] is not None and s["overshoot"] < 200.0, s       # [%]
        assert abs(s["steady_state_error"]) < 25.0, s
    assert a["device"]["peak_stress_ratio"] < 0.5 and not a["device"]["yielded"]
    assert a["controller"]["saturation_events"] < 50
    assert a["timing"]["step_mode"] == "elapsed"
    reports = [values for m in BagReader(bag).messages("/gripper/diagnostics")
               for name, values, _ in diag.read(m.msg) if name.startswith("gripper_controller")]
    assert reports and {float(v["loop_delay"]) for v in reports} == {0.003}
    ages = [float(v["sample_age_mean"]) for v in reports if float(v["sample_age_max"]) > 0]
    assert ages and 0.0 < min(ages) and max(ages) < 0.05
