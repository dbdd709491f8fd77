<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lower_body_description</name>
  <version>0.1.0</version>
  <description>URDF of the fixed-base humanoid lower body and per-joint actuator records (drive train, limits, structural data).</description>
  <maintainer email="team@lower-body.invalid">Lower-body control team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>lower_body_msgs_py</exec_depend>
  <!-- state_publisher (robot_state_publisher's interface); tf2_msgs is optional at run time -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
