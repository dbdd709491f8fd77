"""A push on the pelvis mid-walk, through the distributed stack (the ground walk on the
planarizer, ten slaves, lockstep, ``ppd``): the sim applies it from its ``push_*``
parameters, publishes it, and the walk goes on.

A short walk of 4 steps, pushed forward in a single support (60 N for 0.1 s: 6 N·s, about
half the largest push survived, docs/walking.md) and then laterally (200 N for 0.1 s, which
the planarizer takes), and the same walk unpushed: lockstep runs are the same until the
push, so their difference is the push's doing. Asserted on the sim's ground truth.
"""
from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from lower_body_bringup.ground_truth import GroundTruthLog, walk_metrics
from lower_body_bringup.inprocess import run_inprocess
from lower_body_bringup.stack import StackSpec
from lower_body_msgs_py import topics
from lower_body_runtime import qos
from rclpy.node import Node

STEPS = 4
LEASE = {'liveliness_lease_s': 1.0}  # generous: a loaded machine is no lost slave
FORWARD = (2.2, 0.1, 60.0, 0.0)  # start [s], duration [s], force [N], heading [deg]
LATERAL = (2.8, 0.1, 200.0, 90.0)


def _walk(pushes) -> tuple[GroundTruthLog, list]:
    """The ground truth of the walk with ``pushes``, and the push messages it published."""
    sim = {**LEASE}
    if pushes:
        sim |= {name: [float(p[i]) for p in pushes] for i, name in enumerate(
            ('push_start_s', 'push_duration_s', 'push_force_n', 'push_direction_deg'))}
    spec = StackSpec(legs='both', mode='ppd', task='ground_walk', base='planarized',
                     extra={'master': {'walk_steps': STEPS, **LEASE}, 'slave': LEASE,
                            'sim': sim})
    logs, heard = {}, []

    def listener(context):
        node = Node('push_listener', context=context)
        node.create_subscription(WrenchStamped, topics.GROUND_TRUTH_PUSH, heard.append,
                                 qos.CONTROL)
        return [node]
    run_inprocess(spec, 300.0, extra=listener, started=lambda _c, nodes: logs.setdefault(
        'log', GroundTruthLog.attach(nodes['lower_body_sim'], com=True)))
    return logs['log'], heard


@pytest.fixture(scope='module')
def walks():
    return {'pushed': _walk([FORWARD, LATERAL]), 'unpushed': _walk([])}


def _window(start_s: float, duration_s: float, dt_s: float) -> tuple[int, int]:
    """Log indices of the states just before and just after a push."""
    return round(start_s / dt_s) - 1, round((start_s + duration_s) / dt_s) - 1


def test_the_pushed_walk_completes_without_a_fall(walks):
    log, _ = walks['pushed']
    m = walk_metrics(log, 0.1)
    assert not m.fell, m.fall_reason
    assert m.steps >= STEPS + 1, m.touchdowns_s
    # pushed ahead of the unpushed walk by more than 1 cm, it ends within 2 cm of it (the
    # stabiliser pulls the CoM back onto the plan)
    x, x_unpushed = (np.array(w[0].pelvis)[:, 0] for w in (walks['pushed'], walks['unpushed']))
    n = min(len(x), len(x_unpushed))  # the phase reset ends the walks at different times
    ahead = x[:n] - x_unpushed[:n]
    assert ahead.max() > 0.01
    assert abs(m.distance_m - walk_metrics(walks['unpushed'][0], 0.1).distance_m) < 0.02


def test_the_push_is_applied_over_its_steps_and_published(walks):
    log, heard = walks['pushed']
    push = np.array(log.push)
    for start, duration, force, heading in (FORWARD, LATERAL):
        a, b = _window(start, duration, log.dt_s)
        expected = force * np.array([np.cos(np.radians(heading)), np.sin(np.radians(heading)),
                                     0.0])
        assert np.abs(push[a + 1:b + 1] - expected).max() < 1e-9
        assert not push[a].any() and not push[b + 1].any()
    assert np.abs(push.sum(axis=0) * log.dt_s - [6.0, 20.0, 0.0]).max() < 1e-9
    # on the topic: each push's first step and the step after its last
    seen = [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
             round(m.wrench.force.x, 9), round(m.wrench.force.y, 9)) for m in heard]
    assert seen == [pytest.approx((2.201, 60.0, 0.0)), pytest.approx((2.301, 0.0, 0.0)),
                    pytest.approx((2.801, 0.0, 200.0)), pytest.approx((2.901, 0.0, 0.0))]
    assert not walks['unpushed'][1]


def test_the_push_changes_the_momentum_by_its_impulse(walks):
    """The whole robot's momentum along x changes by the push's impulse and the ground's
    friction impulse (the planarizer's x is free), to 1 % of the push's."""
    log, _ = walks['pushed']
    a, b = _window(*FORWARD[:2], log.dt_s)
    v = np.array(log.com_velocity)
    friction_x = sum(np.einsum('kij,kj->ki', np.array(log.sole_rotation[side]),
                               np.array(log.force[side]))[a + 1:b + 1, 0].sum()
                     for side in ('right', 'left')) * log.dt_s
    impulse = np.array(log.push)[a + 1:b + 1, 0].sum() * log.dt_s
    assert log.mass_kg == pytest.approx(35.0, abs=1e-9)
    assert log.mass_kg * (v[b, 0] - v[a, 0]) == pytest.approx(impulse + friction_x,
                                                              abs=0.01 * impulse)


def test_the_pelvis_gains_impulse_over_mass_right_after_the_push(walks):
    """Against the unpushed walk (the same until the push), the pelvis's forward velocity
    right after the push has changed by J/m = 6 N·s / 35 kg = 0.171 m/s, within 10 %: the
    legs are not rigid (the servos comply, the ground's friction answers), so the pelvis,
    not the whole robot, is where the push lands."""
    pushed, base = walks['pushed'][0], walks['unpushed'][0]
    a, b = _window(*FORWARD[:2], pushed.dt_s)
    x_p, x_u = (np.array(log.pelvis)[:, 0] for log in (pushed, base))
    assert np.array_equal(x_p[:a + 1], x_u[:a + 1])  # the same walk until the push

    def velocity(x, k):  # central difference at the state just after the push
        return (x[k + 1] - x[k - 1]) / (2 * pushed.dt_s)
    gained = velocity(x_p, b) - velocity(x_u, b)
    assert gained == pytest.approx(FORWARD[1] * FORWARD[2] / pushed.mass_kg, rel=0.10)


def test_the_planarizer_takes_the_lateral_push(walks):
    log, _ = walks['pushed']
    pelvis = np.array(log.pelvis)
    assert np.abs(pelvis[:, 1]).max() == 0.0  # y is not a coordinate of the planarized robot
