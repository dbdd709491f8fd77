<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>joint_slave</name>
  <version>0.1.0</version>
  <description>One node per joint: the PPD servo on its motor/gear model, the set-point buffer and watchdog, the lifecycle gate.</description>
  <maintainer email="team@lower-body.invalid">Lower-body control team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lower_body_msgs_py</exec_depend>
  <exec_depend>lower_body_description</exec_depend>
  <exec_depend>lower_body_control</exec_depend>
  <build_depend>lower_body_runtime</build_depend>
  <exec_depend>lower_body_runtime</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
