"""The virtual gripper: simulation node, recorder (optional) and controller (optional).

    ros2 launch flexgripper gripper.launch.py controller:=true
    ros2 launch flexgripper gripper.launch.py record:=false namespace:=left_gripper
    ros2 launch flexgripper gripper.launch.py mechanism:=/path/to/my_gripper.yaml \\
        bag:=runs/today controller:=true
    ros2 launch flexgripper gripper.launch.py step_mode:=elapsed   # real time, wall clock
    ros2 launch flexgripper gripper.launch.py controller:=true \
        mechanism:=$(ros2 pkg prefix flexgripper)/share/flexgripper/config/gripper_piezo.yaml \
        tf_file:=$(ros2 pkg prefix flexgripper)/share/flexgripper/config/identified_tf_piezo.yaml \
        command_topic:=voltage_command                              # the piezo stack, in volts

By default the device runs in lockstep: it publishes /clock, every node follows it
(use_sim_time), and a sample follows the command that answers the last one, so the loop
is the designed sampled loop whatever the machine. ``step_mode:=elapsed`` keeps to the
wall clock instead (a real-time device, no /clock); ``fixed`` steps one period per tick.
In those two the controller's feedback is designed for up to ``loop_delay`` (3 ms) between
a sample and its command acting: the transport's delay, which the sampled design alone
does not survive (half a period of it makes the loop unstable).

With a recorder, the controller starts once the recorder has said it records, so that the
bag holds the loop from its first sample and command.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessIO
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("flexgripper")
    config = os.path.join(share, "config")
    namespace = LaunchConfiguration("namespace")
    mechanism = LaunchConfiguration("mechanism")
    step_mode = LaunchConfiguration("step_mode")
    # the device keeps its own clock (and publishes /clock) unless it follows the wall clock
    sim_time = PythonExpression(["'", step_mode, "' != 'elapsed'"])
    given = LaunchConfiguration("loop_delay")
    # (as '%.9f': YAML reads 5e-05 as a string, not a float)
    loop_delay = PythonExpression(["'%.9f' % ((0.0 if '", step_mode, "' == 'lockstep' else "
                                   "0.003) if '", given, "' == 'auto' else float('", given,
                                   "'))"])
    args = [
        DeclareLaunchArgument("namespace", default_value="gripper",
                              description="namespace of all nodes and topics"),
        DeclareLaunchArgument("mechanism", default_value=os.path.join(config, "gripper.yaml"),
                              description="mechanism YAML file"),
        DeclareLaunchArgument("sim_params", default_value=os.path.join(config, "sim.yaml"),
                              description="parameters of the simulation node"),
        DeclareLaunchArgument("record", default_value="true",
                              description="record the topics to a rosbag2 bag (MCAP)"),
        DeclareLaunchArgument("bag", default_value="",
                              description="bag folder (default: flexgripper_<date>_<time>)"),
        DeclareLaunchArgument("controller", default_value="false",
                              description="start the closed-loop controller of point C"),
        DeclareLaunchArgument("step_mode", default_value="lockstep",
                              choices=["lockstep", "fixed", "elapsed"],
                              description="lockstep: a sample per answered command, simulated "
                                          "time on /clock, use_sim_time everywhere (any "
                                          "machine); fixed: a period per tick on /clock; "
                                          "elapsed: real time on the wall clock"),
        DeclareLaunchArgument("loop_delay", default_value="auto",
                              description="the longest delay [s] from a sample to its "
                                          "command acting that the controller's feedback is "
                                          "designed to stay stable for; auto: 0 in lockstep "
                                          "(the sampled loop is exact), 3 ms in real time "
                                          "(elapsed, fixed: three Python processes over DDS "
                                          "answer a sample in 0.6-2.6 ms on two cores)"),
        DeclareLaunchArgument("controller_params",
                              default_value=os.path.join(config, "controller.yaml"),
                              description="parameters of the controller node"),
        DeclareLaunchArgument("tf_file", default_value="",
                              description="the controller's identified transfer function "
                                          "(default: the installed identified_tf.yaml)"),
        DeclareLaunchArgument("command_topic", default_value="joint_command",
                              choices=["joint_command", "force_command", "voltage_command"],
                              description="where the controller commands: joint_command "
                                          "(stamped forces), force_command, or "
                                          "voltage_command for a mechanism of piezo stacks"),
    ]
    sim = Node(package="flexgripper", executable="sim_node", name="gripper_sim",
               namespace=namespace, output="screen",
               parameters=[LaunchConfiguration("sim_params"),
                           {"mechanism": mechanism, "step_mode": step_mode}])
    recorder = Node(package="flexgripper", executable="recorder_node", name="gripper_recorder",
                    namespace=namespace, output="screen",
                    parameters=[{"bag": LaunchConfiguration("bag"), "mechanism": mechanism,
                                 "use_sim_time": sim_time}],
                    condition=IfCondition(LaunchConfiguration("record")))
    record, with_controller = LaunchConfiguration("record"), LaunchConfiguration("controller")

    def controller(condition):
        return Node(package="flexgripper", executable="controller_node",
                    name="gripper_controller", namespace=namespace, output="screen",
                    parameters=[LaunchConfiguration("controller_params"),
                                {"mechanism": mechanism,
                                 "loop_delay": loop_delay,
                                 "command_topic": LaunchConfiguration("command_topic"),
                                 "tf_file": LaunchConfiguration("tf_file"),
                                 "use_sim_time": sim_time}],
                    condition=condition)
    # with a recorder, the controller starts once the recorder has said it records (its
    # subscriptions exist): the loop starts after it, so the bag holds the loop from its
    # first sample and command (started together, the recorder could match them a few
    # milliseconds late, and a lockstep bag then began in motion)
    after_recorder = controller(IfCondition(with_controller))
    started = []

    def on_output(event):
        if not started and b"recording " in event.text:
            started.append(True)
            return [after_recorder]
        return None
    wait = RegisterEventHandler(OnProcessIO(target_action=recorder, on_stdout=on_output,
                                            on_stderr=on_output),
                                condition=IfCondition(record))
    alone = controller(IfCondition(PythonExpression(
        ["'", with_controller, "' == 'true' and '", record, "' != 'true'"])))
    return LaunchDescription(args + [sim, recorder, wait, alone])
