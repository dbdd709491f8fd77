<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lower_body_control</name>
  <version>0.1.0</version>
  <description>The control maths of the paper, one module per block: drive train, second-order analysis, gain design, PPD, servo, trajectories, CPG, gait, computed torque, the master's planner, the walking controller's building blocks. No rclpy.</description>
  <maintainer email="team@lower-body.invalid">Lower-body control team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>lower_body_msgs_py</exec_depend>
  <exec_depend>lower_body_description</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
