"""Every topic and service name of the stack, defined once.

| name | type | publisher -> subscribers |
| --- | --- | --- |
| ``/joint_states`` | sensor_msgs/JointState | sim -> slaves, master, recorder |
| ``/lower_body/task_joint_states`` | sensor_msgs/JointState | sim -> master (the same states at
  the task rate, when the sim's ``task_state_period_steps`` > 0) |
| ``/lower_body/link_states`` | sensor_msgs/JointState | sim -> reports, tests (the link-side
  angles of a sim with ``links: flexible``; /joint_states is then the motor side) |
| ``/lower_body/imu`` | sensor_msgs/Imu | sim -> controllers, tests (base planarized/floating) |
| ``/lower_body/right_foot/wrench``, ``/lower_body/left_foot/wrench`` | geometry_msgs/WrenchStamped
  | sim -> controllers, tests (base planarized/floating) |
| ``/lower_body/ground_truth/odometry`` | nav_msgs/Odometry | sim -> reports, tests only |
| ``/clock`` | rosgraph_msgs/Clock | sim -> tools with use_sim_time (the master and the
  slaves run on the states' stamps) |
| ``/lower_body/<joint>/setpoint`` | trajectory_msgs/JointTrajectory | master -> slave |
| ``/lower_body/<joint>/effort_command`` | sensor_msgs/JointState | slave -> sim |
| ``/lower_body/<joint>/state`` | std_msgs/Float64MultiArray | slave -> recorder, tools |
| ``/lower_body/<joint>/heartbeat`` | std_msgs/Empty (liveliness only) | slave -> master, sim |
| ``/lower_body/joint_trajectory`` | trajectory_msgs/JointTrajectory | user -> master |
| ``/diagnostics`` | diagnostic_msgs/DiagnosticArray | every node -> anyone |
| ``/robot_description`` | std_msgs/String (transient local) | state_publisher -> anyone |
| ``/tf``, ``/tf_static`` | tf2_msgs/TFMessage | state_publisher -> anyone |
"""
from __future__ import annotations

from lower_body_msgs_py.joints import check_known_joint

JOINT_STATES = '/joint_states'
#: /joint_states at the task rate (every ``task_state_period_steps``-th step), for the master.
TASK_JOINT_STATES = '/lower_body/task_joint_states'
#: The sim's link-side angles and speeds when its joints are flexible (``links: flexible``):
#: for reports and tests only; the encoders, on /joint_states, read the motor side.
LINK_STATES = '/lower_body/link_states'
#: The sim on the ground (its ``base`` parameter planarized or floating, docs/walking.md):
#: the pelvis IMU (sensor_msgs/Imu), each foot's contact wrench about its sole centre
#: (geometry_msgs/WrenchStamped), and for reports and tests only the pelvis's ground truth
#: (nav_msgs/Odometry) and its transform world -> pelvis on /tf (or TF_FALLBACK).
IMU = '/lower_body/imu'
RIGHT_FOOT_WRENCH = '/lower_body/right_foot/wrench'
LEFT_FOOT_WRENCH = '/lower_body/left_foot/wrench'
FOOT_WRENCH = {'right': RIGHT_FOOT_WRENCH, 'left': LEFT_FOOT_WRENCH}
GROUND_TRUTH_ODOMETRY = '/lower_body/ground_truth/odometry'
#: The sim's push on the pelvis (geometry_msgs/WrenchStamped, world: the force at the
#: pelvis's centre of mass), published when it changes: at a push's first and last step.
GROUND_TRUTH_PUSH = '/lower_body/ground_truth/push'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
JOINT_TRAJECTORY = '/lower_body/joint_trajectory'
ROBOT_DESCRIPTION = '/robot_description'
TF = '/tf'
TF_STATIC = '/tf_static'
#: Where the state publisher puts transforms when tf2_msgs is not installed (the PyPI wheels
#: have no tf2_msgs): one geometry_msgs/TransformStamped per message, on our own names so
#: that no tf2 node ever sees a wrong type on /tf.
TF_FALLBACK = '/lower_body/tf'
TF_STATIC_FALLBACK = '/lower_body/tf_static'

NAMESPACE = '/lower_body'

#: Master services (std_srvs/Trigger), relative to the master node's name.
MASTER_START = '/lower_body/master/start'
MASTER_STOP = '/lower_body/master/stop'
MASTER_HOLD = '/lower_body/master/hold'
MASTER_ENABLE = '/lower_body/master/enable'
#: Sudden turn while walking (tasks 'walk'/'turn'): hip yaw moves momentarily.
MASTER_TURN = '/lower_body/master/turn'


def setpoint(joint: str) -> str:
    """Set-point topic of one joint (master -> slave)."""
    return f'{NAMESPACE}/{check_known_joint(joint)}/setpoint'


def effort_command(joint: str) -> str:
    """Effort command topic of one joint (slave -> sim / hardware)."""
    return f'{NAMESPACE}/{check_known_joint(joint)}/effort_command'


def state(joint: str) -> str:
    """Servo state report of one joint, every servo tick (slave -> recorder, tools)."""
    return f'{NAMESPACE}/{check_known_joint(joint)}/state'


def heartbeat(joint: str) -> str:
    """Liveliness of one joint's slave (slave -> master, sim): no samples are published;
    the slave asserts MANUAL_BY_TOPIC liveliness on it from its control loop."""
    return f'{NAMESPACE}/{check_known_joint(joint)}/heartbeat'
