"""The sim's body: the physics and the joint sensors that a :class:`SimSettings` describes."""
from __future__ import annotations

import numpy as np
from lower_body_description.actuators import load_actuators
from lower_body_description.paths import urdf_path
from lower_body_sim.config import SimSettings
from lower_body_sim.physics import make_physics
from lower_body_sim.push import PushSchedule
from lower_body_sim.sensor import Sensor, SensorModel


def make_body(c: SimSettings):
    """(physics, sensor): the robot at its initial posture, the joints nobody drives held by
    pybullet's position motors, on the ground settled onto its soles (``base`` not fixed)."""
    joints = c.robot.all_joints
    actuators = load_actuators(joints=joints)
    initial = c.initial_positions_rad
    ground = {} if c.base == 'fixed' else {'base': c.base, 'friction': c.ground_friction}
    physics = make_physics(str(urdf_path(c.robot.name)), actuators, links=c.links,
                           structural_damping_ratio=c.structural_damping_ratio,
                           substeps=c.flexible_substeps, dt_s=c.dt_s, gui=c.gui,
                           rotor_model=c.rotor_model,
                           initial_positions=dict(zip(joints, initial)), robot=c.robot,
                           **ground)
    held = [j for j in joints if j not in c.driven]
    if held:
        physics.hold_passive(held, {j: initial[joints.index(j)] for j in held})
    if c.base != 'fixed':  # onto the soles, every joint held, before step 0
        physics.settle(c.ground_settle_s)
        physics.pushes = PushSchedule(c.pushes)
    sensor = Sensor(SensorModel.from_encoders(
        np.array([actuators[j].encoder_counts_per_rev for j in joints]),
        np.array([actuators[j].gear_ratio for j in joints]),
        quantise=c.quantise_encoders, position_noise_rad=c.position_noise_rad,
        velocity_noise_rad_s=c.velocity_noise_rad_s, seed=c.noise_seed))
    return physics, sensor
