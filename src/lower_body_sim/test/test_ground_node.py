"""The sim node on the ground (``base: floating``): in lockstep with a fake slave holding the
right leg, each step publishes the IMU, the foot wrenches and the ground truth stamped with
the step of its /joint_states; the compiled fixed-base step never runs (docs/walking.md)."""
from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
import rclpy.executors
from geometry_msgs.msg import TransformStamped, WrenchStamped
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import ALL_JOINTS, leg_joints
from lower_body_runtime import qos
from lower_body_sim.node import SimNode
from lower_body_sim.physics import GroundLowerBody
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState

pytestmark = pytest.mark.dds
DRIVEN = list(leg_joints('right'))
KP, KD = 3000.0, 30.0  # the fake slave's joint PD [N·m/rad, N·m·s/rad]


@pytest.fixture()
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def test_the_floating_sim_publishes_its_sensors_with_every_step(context):
    q0 = [0.0] * len(ALL_JOINTS)
    sim = SimNode(context=context, parameter_overrides=[
        Parameter('joints', value=DRIVEN), Parameter('base', value='floating'),
        Parameter('initial_positions', value=q0), Parameter('quantise_encoders', value=False)])
    probe = rclpy.create_node('probe', context=context)
    got = {name: [] for name in (topics.JOINT_STATES, topics.IMU, topics.RIGHT_FOOT_WRENCH,
                                 topics.LEFT_FOOT_WRENCH, topics.GROUND_TRUTH_ODOMETRY,
                                 topics.TF_FALLBACK)}
    types = {topics.JOINT_STATES: JointState, topics.IMU: Imu,
             topics.RIGHT_FOOT_WRENCH: WrenchStamped, topics.LEFT_FOOT_WRENCH: WrenchStamped,
             topics.GROUND_TRUTH_ODOMETRY: Odometry, topics.TF_FALLBACK: TransformStamped}
    for name, box in got.items():
        probe.create_subscription(types[name], name, box.append, 1000)
    pubs = {j: probe.create_publisher(JointState, topics.effort_command(j), qos.CONTROL)
            for j in DRIVEN}
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    for node in (sim, probe):
        executor.add_node(node)
    try:
        assert isinstance(sim.physics, GroundLowerBody)
        assert sim._nominal_step is None  # the compiled step is the fixed base's only
        if sim.pub_base_tf.topic_name != topics.TF_FALLBACK:
            pytest.skip('tf2_msgs is installed: the base goes to /tf')
        steps = 150
        while sim.step < steps:
            step = sim.step
            for j in DRIVEN:  # the fake slave: a PD about the start posture
                i = ALL_JOINTS.index(j)
                tau = -KP * (sim._true_q[i] - q0[i]) - KD * sim._true_v[i]
                msg = JointState(name=[j], effort=[float(tau)])
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(sim.stamp_ns, 10**9)
                pubs[j].publish(msg)
            deadline = time.monotonic() + 10.0
            while sim.step == step and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
            assert sim.step > step, f'step {step} was not taken'
        last = sim.stamp_ns
        end = time.monotonic() + 20.0
        while time.monotonic() < end:  # what is still queued: every topic's last step
            executor.spin_once(timeout_sec=0.002)
            if all(last in {_stamp(m) for m in got[name][-5:]} for name in got):
                break
        states = {_stamp(m) for m in got[topics.JOINT_STATES]}
        for name in got:  # every step's sensors, stamped as its joint states
            stamps = [_stamp(m) for m in got[name]]
            assert set(stamps) == states, name
            assert last in stamps, name
        imu = next(m for m in got[topics.IMU] if _stamp(m) == last)
        truth = sim.physics.imu()
        assert imu.header.frame_id == 'pelvis'
        assert [imu.linear_acceleration.x, imu.linear_acceleration.y,
                imu.linear_acceleration.z] == pytest.approx(list(truth.specific_force))
        assert imu.linear_acceleration.z == pytest.approx(9.81, rel=0.02)
        fz = 0.0
        for name, side in ((topics.RIGHT_FOOT_WRENCH, 'right'),
                           (topics.LEFT_FOOT_WRENCH, 'left')):
            w = next(m for m in got[name] if _stamp(m) == last)
            assert w.header.frame_id == f'{side}_sole'
            assert w.wrench.force.z == pytest.approx(sim.physics.foot_wrench(side).force[2])
            fz += w.wrench.force.z
        assert fz == pytest.approx(sim.physics.total_mass_kg() * 9.81, rel=0.03)
        odom = next(m for m in got[topics.GROUND_TRUTH_ODOMETRY] if _stamp(m) == last)
        assert (odom.header.frame_id, odom.child_frame_id) == ('world', 'pelvis')
        assert odom.pose.pose.position.z == pytest.approx(sim.physics.standing_height_m,
                                                          abs=0.01)
        tf = next(m for m in got[topics.TF_FALLBACK] if _stamp(m) == last)
        assert tf.child_frame_id == 'pelvis'
        assert tf.transform.translation.z == pytest.approx(odom.pose.pose.position.z)
        assert np.isfinite(sim.physics.base_state().position).all()
    finally:
        executor.shutdown()
        probe.destroy_node()
        sim.destroy_node()


def test_the_fixed_sim_has_no_ground_and_no_ground_topics(context):
    sim = SimNode(context=context, parameter_overrides=[Parameter('joints', value=DRIVEN)])
    try:
        assert sim.base == 'fixed'
        assert not isinstance(sim.physics, GroundLowerBody)
        assert not hasattr(sim, 'pub_imu')
        names = {n for n, _ in sim.get_topic_names_and_types()}
        assert topics.IMU not in names and topics.GROUND_TRUTH_ODOMETRY not in names
    finally:
        sim.destroy_node()


def test_flexible_links_need_the_fixed_base(context):
    from lower_body_msgs_py.errors import ConfigError

    with pytest.raises(ConfigError, match='links'):
        SimNode(context=context, parameter_overrides=[
            Parameter('links', value='flexible'), Parameter('base', value='floating')])


def test_pushes_need_a_ground_base_and_reach_the_physics(context):
    from lower_body_msgs_py.errors import ConfigError
    from lower_body_sim.push import Push

    push = [Parameter('push_start_s', value=[0.5]), Parameter('push_duration_s', value=[0.1]),
            Parameter('push_force_n', value=[40.0]), Parameter('push_direction_deg', value=[90.0])]
    with pytest.raises(ConfigError, match='push_force_n'):
        SimNode(context=context, parameter_overrides=push)
    sim = SimNode(context=context, parameter_overrides=push + [
        Parameter('base', value='floating')])
    try:
        assert sim.physics.pushes.pushes == (Push(0.5, 0.1, 40.0, 90.0),)
        assert sim.physics.time_s == 0.0  # the settle does not count
    finally:
        sim.destroy_node()
