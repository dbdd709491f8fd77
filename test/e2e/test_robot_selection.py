"""The robot selection through the stack: the ``ankle_roll`` robot's slaves (six a leg, the
ankle roll among them) hold it on the fixed base, the sim's compiled step and the master's
fixed-base ctc model on its twelve joints."""
from __future__ import annotations

import numpy as np
from lower_body_bringup.inprocess import run_inprocess
from lower_body_bringup.stack import StackSpec
from lower_body_msgs_py.joints import ANKLE_ROLL

LEASE = {'liveliness_lease_s': 1.0}


def test_the_ankle_roll_robot_holds_still_on_the_fixed_base():
    spec = StackSpec(legs='right', mode='ctc', task='hold', robot='ankle_roll',
                     extra={'sim': {'max_steps': 1000, **LEASE}, 'slave': LEASE,
                            'master': LEASE})
    assert [n.name for n in spec.nodes() if n.role == 'slave'][-1] == 'right_ankle_roll_slave'
    assert all(n.parameters['robot'] == 'ankle_roll' for n in spec.nodes()
               if n.role in ('sim', 'master', 'slave'))
    nodes = run_inprocess(spec, 120.0)
    sim = nodes['lower_body_sim']
    assert sim.joint_names == ANKLE_ROLL.all_joints
    assert sim._nominal_step is not None  # the compiled fixed-base step, on twelve joints
    assert np.abs(sim._true_q).max() < 1e-4 and np.abs(sim._true_v).max() < 1e-2
    assert nodes['master'].planner.robot is ANKLE_ROLL


def test_the_paper_robot_adds_no_parameter():
    for node in StackSpec(legs='both').nodes():
        assert 'robot' not in node.parameters, node.name
