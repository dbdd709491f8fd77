"""The slave's parameters: declared once, validated, handed to the servo as frozen values."""
from __future__ import annotations

from dataclasses import dataclass

from lower_body_control.servo import ServoConfig, servo_config
from lower_body_msgs_py.errors import ConfigError
from lower_body_runtime import params, qos
from rclpy.node import Node

MODES = ('ppd', 'ctc')
CLOCK_MODES = ('lockstep', 'realtime')


@dataclass(frozen=True, slots=True)
class SlaveSettings:
    """Validated settings of one slave node."""

    servo: ServoConfig
    mode: str
    clock_mode: str
    lockstep_wait_timeout_s: float
    lease_s: float
    autostart: bool
    sensor_timeout_s: float = 0.5


def declare_and_load(node: Node) -> SlaveSettings:
    """Declare every slave parameter and build the validated settings."""
    joint = params.text(node, 'joint', '', 'Joint this slave servos, e.g. right_knee_pitch.',
                        required=True)
    robot = params.robot(node)
    if joint not in robot.all_joints:
        raise ConfigError(f'parameters of node {node.get_fully_qualified_name()}', 'joint',
                          f'one of {list(robot.all_joints)}', joint)
    mode = params.choice(node, 'mode', 'ppd', MODES,
                         'Control law: ppd (independent joint) or ctc (with the feed-forward '
                         'share of the master computed-torque model).')
    clock_mode = params.choice(node, 'clock_mode', 'lockstep', CLOCK_MODES,
                               'lockstep: answer every sim step; realtime: wall clock.')
    omega_n = params.number(node, 'natural_frequency_rad_s', 0.0,
                            'Servo natural frequency ω_n [rad/s]; 0 = designed from the '
                            'structural resonance (Eq. 36-37).', minimum=0.0)
    zeta = params.number(node, 'damping_ratio', 1.0, 'Servo damping ratio ζ (1 = critical).',
                         strictly_positive=True)
    hold = params.number(node, 'hold_timeout_s', 0.1,
                         'Set-point older than this [s] -> hold position.', strictly_positive=True)
    brake = params.number(node, 'brake_timeout_s', 0.3,
                          'Set-point older than this [s] -> damped brake.', strictly_positive=True)
    margin = params.number(node, 'position_margin_rad', 0.02,
                           'Soft margin inside the URDF position limits [rad].', minimum=0.0)
    wait = params.number(node, 'lockstep_wait_timeout_s', 5.0,
                         'Lockstep: wall time to wait for a due set-point before treating the '
                         'master as lost [s]. Sim time does not advance while the slave waits, '
                         'so waiting is safe; a shorter value trades determinism under heavy '
                         'load for faster fault detection.', strictly_positive=True)
    lease = params.number(node, 'liveliness_lease_s', qos.default_lease_s(clock_mode),
                          'Liveliness lease of this slave\'s topics and of the master\'s '
                          f'set-points [s] (default {qos.LEASE_S:g} in real time, '
                          f'{qos.LOCKSTEP_LEASE_S:g} in lockstep).', strictly_positive=True)
    autostart = params.flag(node, 'autostart', True,
                            'Configure and activate (energise) at start-up.')
    sensor_timeout = params.number(node, 'sensor_timeout_s', 0.5,
                                   'Real time: no /joint_states for this long [s, wall] -> '
                                   'report and latch the brake.', strictly_positive=True)
    if brake < hold:
        raise ConfigError(f'parameters of node {node.get_fully_qualified_name()}',
                          'brake_timeout_s', f'>= hold_timeout_s ({hold})', brake)
    servo = servo_config(joint, mode, omega_n, zeta, robot=robot, hold_timeout_s=hold,
                         brake_timeout_s=brake, position_margin_rad=margin)
    return SlaveSettings(servo=servo, mode=mode, clock_mode=clock_mode,
                         lockstep_wait_timeout_s=wait, lease_s=lease, autostart=autostart,
                         sensor_timeout_s=sensor_timeout)
