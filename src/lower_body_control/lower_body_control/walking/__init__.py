"""The walking controller's pure building blocks (no rclpy), one module per block.

* :mod:`.standing`: the standing posture and what it fixes (CoM height, hip spacing);
* :mod:`.footsteps`: timed footsteps and the ZMP reference from gait parameters;
* :mod:`.zmp_preview`: the CoM trajectory by ZMP preview control (Kajita et al. 2003);
* :mod:`.swing`: swing-foot trajectories between footsteps;
* :mod:`.leg_ik`: each leg's inverse kinematics with Pinocchio;
* :mod:`.stabilizer`: the measured ZMP from the foot wrenches, a ZMP feedback term and the
  touchdown detector.
"""
