<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lower_body_runtime</name>
  <version>0.1.0</version>
  <description>What spins the nodes: the executor and its compiled rcl wait, receive-thread dispatch, real-time scheduling, liveliness supervision, parameter helpers, QoS profiles and Fast DDS profiles.</description>
  <maintainer email="team@lower-body.invalid">Lower-body control team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl</exec_depend>
  <exec_depend>lower_body_msgs_py</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
