"""Robot description: URDF and per-joint actuator records.

* :func:`.paths.urdf_path`, :func:`.paths.actuators_path` — where the files are.
* :func:`.actuators.load_actuators` — the validated, frozen actuator records.
* :func:`.limits.load_joint_limits` — position/velocity/effort limits from the URDF.
"""
