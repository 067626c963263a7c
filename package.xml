<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flexgripper</name>
  <version>0.1.0</version>
  <description>
    A compliant micro-gripper (one piece of aluminium with flexure hinges) as a real-time
    virtual device: hinge compliance matching 2-D FEM, the segmented mechanism, exact
    real-time dynamics, a simulation node, a closed-loop controller node on an identified
    transfer function, and MCAP recording and analysis.
  </description>
  <maintainer email="maintainers@users.noreply.flexgripper.example">flexgripper maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS mode -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <!-- core library -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python-control-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- scikit-fem has no rosdep key: pip install scikit-fem (see README) -->
  <!-- threadpoolctl (pip): the re-simulation between samples keeps BLAS on one thread
       with it (the same bits on any machine); without it BLAS runs as it is -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>launch_testing</test_depend>
  <test_depend>launch_testing_ros</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
