<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ros2_residual_ik</name>
  <version>0.1.0</version>
  <description>Inverse-kinematics service node for ROS 2: the residual-based generalized
    solution of Goldenberg, Benhabib and Fenton (1985), with a ROS-free solver core.</description>
  <maintainer email="maintainers@residual-ik.org">ros2_residual_ik maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every package the code imports is declared (REP 149), also those that rclpy brings
       in anyway; test/test_packaging.py checks this against the imports. -->
  <!-- setup.py -->
  <buildtool_depend>python3-setuptools</buildtool_depend>

  <!-- the node and the client (ros2_residual_ik/ros/) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <!-- diagnostics, markers, lifecycle and tf (ros2_residual_ik/ros/) -->
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>shape_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>moveit_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>ros2_residual_ik_interfaces</exec_depend>
  <!-- the shipped robot files, found through the ament index (config.py, the launch file) -->
  <exec_depend>ament_index_python</exec_depend>
  <!-- launch/residual_ik.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- the solver core -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-llvmlite</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <!-- Ruckig's Python bindings come from PyPI (pip install ruckig) -->
  <exec_depend>python3-ruckig-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
