<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fivebar_driver</name>
  <version>0.1.0</version>
  <description>Driver for the five-bar robot (simulated motors, incremental encoders, 64-index homing) and the simulated laser interferometer.</description>
  <maintainer email="dev@fivebar.invalid">fivebar developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>fivebar_interfaces_py</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the cia402 backend needs canopen 2.4.1 and python-can 4.6.1: pinned in
       requirements-py.txt and installed by scripts/setup (no rosdep keys are declared for them) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
