"""The physics step's cost with contacts against without: the same robot, both legs driven
by a stiff PD about the ground walk's start posture, in the air on the fixed base and
standing on its soles (the planarizer; the free base), one process, no DDS.

Each sample is the mean wall time of ``physics.step`` over a run of steps (the rotor
shaping's :meth:`prepare` included, as the sim's step has it; the PD's own arithmetic is
outside the timed call), after a warm-up that lets the standing robot settle.
"""
from __future__ import annotations

import time

import numpy as np
from lower_body_control.ground_walk import GroundWalkParams, start_posture
from lower_body_description.actuators import load_actuators
from lower_body_description.paths import urdf_path
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_sim.physics import make_physics

#: The cases: the sim's ``base``, and what touches the ground.
BASES = {'fixed': 'in the air, no ground', 'planarized': 'standing on the planarizer',
         'floating': 'standing, free base'}
#: The PD about the start posture [N·m/rad, N·m·s/rad] (docs/walking.md's stance test).
STIFFNESS, DAMPING = 3000.0, 30.0


def step_cost_us(base: str, steps: int, warmup: int = 200) -> tuple[float, int]:
    """(mean µs per ``physics.step``, ground contact points at the end) of ``base``."""
    q0 = np.array([float(v) for v in start_posture(GroundWalkParams())])
    ground = {} if base == 'fixed' else {'base': base}
    physics = make_physics(str(urdf_path()), load_actuators(),
                           initial_positions=dict(zip(ALL_JOINTS, q0, strict=True)), **ground)
    try:
        spent = 0
        for k in range(warmup + steps):
            q, v = physics.read()
            tau = STIFFNESS * (q0 - q) - DAMPING * v
            t0 = time.perf_counter_ns()
            physics.step(tau)
            if k >= warmup:
                spent += time.perf_counter_ns() - t0
        contacts = 0 if base == 'fixed' else len(physics._p.getContactPoints(
            bodyA=physics._body, bodyB=physics._ground, physicsClientId=physics._client))
        return spent / steps * 1e-3, contacts
    finally:
        physics.close()


def contact_costs(steps: int, repeat: int) -> dict[str, dict]:
    """Per base: ``repeat`` samples of µs per step (the bases in turn each round, so that the
    machine's drifting load hits each alike) and the contact points."""
    out = {base: {'us': [], 'contacts': 0} for base in BASES}
    for _ in range(repeat):
        for base in BASES:
            us, contacts = step_cost_us(base, steps)
            out[base]['us'].append(us)
            out[base]['contacts'] = contacts
    return out
