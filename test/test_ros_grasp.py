"""A grasp over real ROS 2: the controller's gripper_cmd action (control_msgs/GripperCommand)
and the sim node's object services and contact topics, in lockstep; the action in real
time.

Needs ROS 2 Jazzy (rclpy, control_msgs and the message packages); skipped where rclpy or
control_msgs is not installed.
"""

import math
import time

import pytest

rclpy = pytest.importorskip(
    "rclpy", reason="rclpy (ROS 2 Jazzy) is not installed here; these tests run on a ROS "
                    "machine (README: 'Testing the ROS nodes')")
pytest.importorskip("control_msgs.action",
                    reason="control_msgs (ROS 2 Jazzy) is not installed here: no "
                           "GripperCommand action to test")

from rclpy.parameter import Parameter  # noqa: E402

from conftest import wait_for  # noqa: E402

ROS_DOMAIN = 80
OPEN_GAP = 0.22e-3                        # wider than the 0.2 mm bead
GRIP_FORCE = 1e-3                         # [N]


class Gripper:
    """A plain rclpy client of the interface: the gripper_cmd action, the sim node's
    Trigger services, and what contact_jaw_r carries."""

    def __init__(self, context, add):
        from control_msgs.action import GripperCommand
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from rclpy.action import ActionClient
        from rclpy.qos import qos_profile_sensor_data

        self.GripperCommand = GripperCommand
        self.node = add(rclpy.create_node("grasp_probe", namespace="gripper",
                                          context=context))
        self.action = ActionClient(self.node, GripperCommand, "gripper_cmd")
        self.contact = []
        self.node.create_subscription(WrenchStamped, "contact_jaw_r", self.contact.append,
                                      qos_profile_sensor_data)
        self.pose = []
        self.node.create_subscription(PoseStamped, "object_pose", self.pose.append,
                                      qos_profile_sensor_data)
        self.feedback = []

    def send(self, position, max_effort):
        """Send a goal; (goal handle, its result future)."""
        goal = self.GripperCommand.Goal()
        goal.command.position, goal.command.max_effort = position, max_effort
        sent = self.action.send_goal_async(
            goal, feedback_callback=lambda fb: self.feedback.append(fb.feedback))
        assert wait_for(sent.done, 10.0), "no answer to the goal request"
        handle = sent.result()
        assert handle.accepted
        return handle, handle.get_result_async()

    def run(self, position, max_effort, timeout=45.0):
        """A goal to its end: (status, result, wall time)."""
        t0 = time.monotonic()
        _, result = self.send(position, max_effort)
        assert wait_for(result.done, timeout), f"goal {position}, {max_effort} not done"
        r = result.result()
        return r.status, r.result, time.monotonic() - t0

    def trigger(self, name):
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, f"/gripper/gripper_sim/{name}")
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        assert wait_for(future.done, 10.0)
        return future.result()


def contact_force(msg) -> float:
    f = msg.wrench.force
    return math.hypot(f.x, f.y)


def test_gripper_action_grasps_the_bead_in_lockstep(ros):
    """Open, place the bead, close on it with 1 mN: stalled on the object at the grip force
    (the goal's effort and the sim's contact force), then open again: reached."""
    from action_msgs.msg import GoalStatus

    from flexgripper.ros.controller_node import ControllerRosNode
    from flexgripper.ros.sim_node import SimNode

    t_start = time.monotonic()
    context, add = ros
    ctrl = add(ControllerRosNode(context=context, parameter_overrides=[
        Parameter("use_sim_time", value=True),
        Parameter("command_topic", value="joint_command")]))
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter("step_mode", value="lockstep")]))
    g = Gripper(context, add)
    assert g.action.wait_for_server(timeout_sec=10.0)
    assert wait_for(lambda: ctrl.logic.y is not None and len(ctrl.logic.adopted) > 0, 20.0)

    # no object: the contact topics are silent
    status, res, wall_open = g.run(OPEN_GAP, 0.0)
    assert status == GoalStatus.STATUS_SUCCEEDED, (status, res)
    assert res.reached_goal and not res.stalled
    assert res.position == pytest.approx(OPEN_GAP, abs=1e-6)
    assert g.contact == []

    # closing with no grip force is refused: aborted at once, the jaws stay open
    status, res, _ = g.run(0.1e-3, 0.0, timeout=10.0)
    assert status == GoalStatus.STATUS_ABORTED
    assert not res.reached_goal and not res.stalled
    assert res.position == pytest.approx(OPEN_GAP, abs=1e-6)

    placed = g.trigger("place_object")
    assert placed.success, placed.message
    assert "placed" in placed.message
    again = g.trigger("remove_object"), g.trigger("remove_object"), g.trigger("place_object")
    assert [r.success for r in again] == [True, False, True], [r.message for r in again]

    n_fb = len(g.feedback)
    # ~0.11 s of simulated time, 20-30 s of wall time on an idle 2-core machine (the contact
    # simulation is slow through the impacts); the timeout leaves room for a loaded one
    status, res, wall_close = g.run(0.1e-3, GRIP_FORCE, timeout=120.0)
    n_contact = len(g.contact)
    print(f"grasp: status {status}, position {res.position * 1e3:.5g} mm, effort "
          f"{res.effort * 1e3:.5g} mN, stalled {res.stalled}, reached {res.reached_goal}; "
          f"{wall_close:.1f} s wall, {len(g.feedback) - n_fb} feedback messages; "
          f"lockstep late commands {sim.logic.gate.late}")
    assert status == GoalStatus.STATUS_SUCCEEDED, (status, res)
    assert res.stalled and not res.reached_goal
    assert res.effort == pytest.approx(GRIP_FORCE, rel=0.05)
    assert res.position == pytest.approx(0.2e-3, rel=0.05)         # the bead's diameter
    assert len(g.feedback) > n_fb
    fb = g.feedback[-1]
    assert 0.19e-3 < fb.position < OPEN_GAP and not fb.reached_goal
    # the device's own contact force, on samples after the goal ended: the grip is held
    assert wait_for(lambda: len(g.contact) > n_contact + 5, 10.0)
    force = contact_force(g.contact[-1])
    print(f"contact_jaw_r after the grasp: {force * 1e3:.5g} mN ({len(g.contact)} messages)")
    assert force == pytest.approx(GRIP_FORCE, rel=0.10)
    assert g.contact[-1].header.frame_id == "gripper_base"
    assert g.pose and g.pose[-1].pose.position.y == pytest.approx(9.305e-3, abs=1e-5)

    status, res, wall_reopen = g.run(OPEN_GAP, 0.0, timeout=60.0)
    print(f"reopen: status {status}, position {res.position * 1e3:.5g} mm, "
          f"{wall_reopen:.1f} s wall; whole test {time.monotonic() - t_start:.1f} s")
    assert status == GoalStatus.STATUS_SUCCEEDED, (status, res)
    assert res.reached_goal and not res.stalled
    assert res.position == pytest.approx(OPEN_GAP, abs=1e-6)
    assert sim.logic.refused == 0


def test_gripper_action_cancel_holds_the_jaws(ros):
    """A closing goal cancelled on its way (no object): cancelled, and the jaws stop where
    they were instead of going on to the goal's gap."""
    from action_msgs.msg import GoalStatus

    from flexgripper.ros.controller_node import ControllerRosNode
    from flexgripper.ros.sim_node import SimNode

    context, add = ros
    ctrl = add(ControllerRosNode(context=context, parameter_overrides=[
        Parameter("use_sim_time", value=True),
        Parameter("command_topic", value="joint_command")]))
    add(SimNode(context=context, parameter_overrides=[Parameter("step_mode", value="lockstep"),
                                                      Parameter("marker_rate", value=0.0)]))
    g = Gripper(context, add)
    assert g.action.wait_for_server(timeout_sec=10.0)
    assert wait_for(lambda: ctrl.logic.y is not None, 20.0)
    grasp = ctrl.logic.grasp
    status, _, _ = g.run(OPEN_GAP, 0.0)
    assert status == GoalStatus.STATUS_SUCCEEDED
    # (approach at 0.3 mm/s: 0.07 mm of gap to the rest gap takes 230 ms of simulated time)
    handle, result = g.send(0.1e-3, GRIP_FORCE)
    start = grasp.gap(ctrl.logic.y)
    assert wait_for(lambda: grasp.gap(ctrl.logic.y) < start - 5e-6, 20.0)
    cancel = handle.cancel_goal_async()
    assert wait_for(cancel.done, 10.0) and len(cancel.result().goals_canceling) == 1
    assert wait_for(result.done, 10.0)
    r = result.result()
    assert r.status == GoalStatus.STATUS_CANCELED, r.status
    assert not r.result.reached_goal and not r.result.stalled
    held = r.result.position
    stamp = ctrl.logic.sample_ns
    assert wait_for(lambda: ctrl.logic.sample_ns > stamp + 50_000_000, 20.0)   # 50 ms later
    assert grasp.gap(ctrl.logic.y) == pytest.approx(held, abs=2e-6)
    assert grasp.gap(ctrl.logic.y) > 0.2e-3


def test_gripper_action_in_real_time(ros):
    """The action in real time (``step_mode: elapsed``, the wall clock; the controller's
    feedback on its intake thread, which wakes the executor for the goal's task): an open
    goal reaches its gap within a fraction of a second, with feedback on the way, and a
    cancelled close holds the jaws."""
    import threading

    from rclpy.executors import SingleThreadedExecutor

    from flexgripper.ros.controller_node import ControllerRosNode

    context, add = ros
    ctrl = ControllerRosNode(context=context, parameter_overrides=[
        Parameter("loop_delay", value=0.003)])
    assert ctrl.intake.served
    # the controller on an executor of its own, as in its process: nothing else wakes it
    # but its 1 Hz diagnostics, its services and the intake's wake for a running goal
    own, stop = SingleThreadedExecutor(context=context), threading.Event()
    own.add_node(ctrl)

    def spin():
        while not stop.is_set():
            own.spin_once(timeout_sec=0.05)
    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        _real_time_goals(context, add, ctrl)
    finally:
        stop.set()
        spinner.join(timeout=10)
        own.shutdown()
        ctrl.destroy_node()


def _real_time_goals(context, add, ctrl):
    from action_msgs.msg import GoalStatus

    from flexgripper.ros.sim_node import SimNode

    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter("step_mode", value="elapsed"), Parameter("marker_rate", value=0.0)]))
    assert sim._sample_bytes is not None          # (its samples as CDR bytes)
    g = Gripper(context, add)
    assert g.action.wait_for_server(timeout_sec=10.0)
    assert wait_for(lambda: ctrl.logic.y is not None, 20.0)
    status, res, wall = g.run(OPEN_GAP, 0.0, timeout=20.0)
    assert status == GoalStatus.STATUS_SUCCEEDED, (status, res)
    assert res.reached_goal and not res.stalled
    assert res.position == pytest.approx(OPEN_GAP, abs=2e-6)
    assert g.feedback and wall < 1.0, wall
    # an object between the open jaws: its topics too (the sample as messages, the object's
    # with them), and once it is gone they stop
    assert g.trigger("place_object").success
    assert wait_for(lambda: len(g.pose) > 20, 5.0)
    assert g.trigger("remove_object").success
    time.sleep(0.2)                       # (what was in flight arrives)
    n_pose = len(g.pose)
    time.sleep(0.2)                       # 200 more samples, none of them the object's
    assert len(g.pose) == n_pose
    grasp = ctrl.logic.grasp
    n_fb = len(g.feedback)
    handle, result = g.send(0.1e-3, GRIP_FORCE)
    start = grasp.gap(ctrl.logic.y)
    assert wait_for(lambda: grasp.gap(ctrl.logic.y) < start - 5e-6, 20.0)
    time.sleep(0.2)
    # the goal's task runs after each batch of samples the intake takes, not only at the
    # executor's other wakes: 22 feedback messages in these 0.2 s were measured, 5 without
    # the intake's wake
    assert len(g.feedback) - n_fb > 10, len(g.feedback) - n_fb
    cancel = handle.cancel_goal_async()
    assert wait_for(cancel.done, 10.0) and len(cancel.result().goals_canceling) == 1
    assert wait_for(result.done, 10.0)
    r = result.result()
    assert r.status == GoalStatus.STATUS_CANCELED, r.status
    time.sleep(0.1)                          # 100 ms later, the jaws where they were
    assert grasp.gap(ctrl.logic.y) == pytest.approx(r.result.position, abs=3e-6)
