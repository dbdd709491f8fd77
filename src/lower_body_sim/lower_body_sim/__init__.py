"""The simulator that stands in for the hardware.

* :mod:`.physics` — :class:`~.physics.PybulletLowerBody`, the pure pybullet backend (no rclpy):
  actuator torques in, joint positions and velocities out, with the drive train's reflected
  rotor inertia and damping (paper Eq. 14) and the actuators' torque limits.
"""
