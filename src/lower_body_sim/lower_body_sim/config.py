"""The sim's parameters: declared once, validated, turned into frozen settings."""
from __future__ import annotations

from dataclasses import dataclass

from lower_body_control.servo import BRAKE_DAMPING_NM_S_RAD, BRAKE_STIFFNESS_NM_RAD
from lower_body_msgs_py import topics
from lower_body_msgs_py.errors import ConfigError
from lower_body_msgs_py.joints import PAPER, Robot
from lower_body_msgs_py.rates import SIM_DT_S
from lower_body_runtime import params, qos
from lower_body_runtime.senders import expected_writer
from lower_body_runtime.supervision import LOCKSTEP_GRACE_S
from lower_body_sim.push import push_schedule
from rclpy.node import Node


@dataclass(frozen=True)
class SimSettings:
    """Validated settings of the sim node (SI units)."""

    driven: tuple[str, ...]
    clock_mode: str
    dt_s: float
    initial_positions_rad: tuple[float, ...]   # in the order of robot.all_joints
    gui: bool
    rotor_model: bool
    quantise_encoders: bool
    position_noise_rad: float
    velocity_noise_rad_s: float
    noise_seed: int
    clock_period_steps: int
    task_state_period_steps: int
    resend_period_s: float
    resend_max_s: float
    max_steps: int
    command_timeout_s: float
    brake_damping_nm_s_rad: float
    brake_stiffness_nm_rad: float
    lease_s: float
    lockstep_grace_s: float
    wait_for_subscribers: int
    wait_for_nodes: tuple[str, ...]
    probe_output: str
    slave_name_format: str = '{joint}_slave'
    links: str = 'rigid'
    structural_damping_ratio: float = 0.02
    flexible_substeps: int = 2
    base: str = 'fixed'
    ground_friction: float = 0.8
    ground_settle_s: float = 0.2
    robot: Robot = PAPER
    pushes: tuple = ()  # lower_body_sim.push.Push, in sim time


def declare_and_load(node: Node) -> SimSettings:
    """Declare every sim parameter and build the validated settings."""
    src = f'parameters of node {node.get_fully_qualified_name()}'
    robot = params.robot(node)
    all_joints = robot.all_joints
    driven = params.string_list(node, 'joints', list(robot.leg_joints('right')),
                                'Joints driven by slaves; the others are held still.')
    unknown = [j for j in driven if j not in all_joints]
    if unknown or not driven:
        raise ConfigError(src, 'joints', f'a non-empty subset of {list(all_joints)}', driven)
    clock_mode = params.choice(node, 'clock_mode', 'lockstep', ('lockstep', 'realtime'),
                               'lockstep: step when all slaves answered; realtime: wall clock.')
    dt = params.number(node, 'dt_s', SIM_DT_S, 'Physics step [s].', strictly_positive=True)
    initial = params.number_list(node, 'initial_positions', [0.0] * len(all_joints),
                                 'Initial joint positions [rad] in the order of the robot\'s '
                                 'joints (right leg, then left, each pelvis to foot).')
    if len(initial) != len(all_joints):
        raise ConfigError(src, 'initial_positions', f'{len(all_joints)} numbers', initial)
    gui = params.flag(node, 'gui', False, 'Open a pybullet window.')
    rotor = params.flag(node, 'rotor_model', True,
                        'Model the reflected rotor inertia η²I_a and damping (Eq. 14).')
    quantise = params.flag(node, 'quantise_encoders', True,
                           'Quantise positions to the motor encoder resolution.')
    pos_noise = params.number(node, 'position_noise_rad', 0.0, 'Position noise σ [rad].',
                              minimum=0.0)
    vel_noise = params.number(node, 'velocity_noise_rad_s', 0.0, 'Velocity noise σ [rad/s].',
                              minimum=0.0)
    seed = params.integer(node, 'noise_seed', 0, 'Seed of the sensor noise.')
    clock_period = params.integer(
        node, 'clock_period_steps', 10,
        'Publish /clock every this many steps (10: 100 Hz at dt = 1 ms). use_sim_time nodes '
        'only stamp logs and diagnostics with it; control runs on the message stamps, exact '
        'at every step. 1 = every step, as Gazebo does.', minimum=1)
    task_state_period = params.integer(
        node, 'task_state_period_steps', 0,
        f'Also publish every this many steps\' joint states on {topics.TASK_JOINT_STATES} '
        '(0 = not): the master plans at the task rate, and reading them there it wakes only '
        'at its ticks (a 200 Hz task at dt = 1 ms: 5).')
    resend = params.number(
        node, 'resend_period_s', 0.005,
        'Lockstep: re-send the current step when it has not been fully answered within this '
        'wall time [s] (a datagram lost by a best-effort reader), then at doubling intervals '
        'up to resend_max_s; at first no sooner than twice the longest recent gap between '
        'answers that came without a re-send (a loaded machine, not a loss: '
        'lockstep.ResendBackoff).', strictly_positive=True)
    resend_max = params.number(node, 'resend_max_s', 0.1,
                               'Lockstep: longest interval between re-sends [s].',
                               strictly_positive=True)
    if resend_max < resend:
        raise ConfigError(src, 'resend_max_s', f'>= resend_period_s ({resend})', resend_max)
    max_steps = params.integer(node, 'max_steps', 0,
                               'Stop after this many steps (0 = run until stopped).')
    command_timeout = params.number(
        node, 'command_timeout_s', 0.1,
        'No fresh command for a joint for this long [s] -> damped brake on that joint.',
        strictly_positive=True)
    brake_damping = params.number(node, 'brake_damping_nm_s_rad', BRAKE_DAMPING_NM_S_RAD,
                                  'Damping of the sim watchdog brake [N·m·s/rad].',
                                  minimum=0.0)
    brake_stiffness = params.number(
        node, 'brake_stiffness_nm_rad', BRAKE_STIFFNESS_NM_RAD,
        'Holding stiffness of the sim watchdog brake about where it engaged [N·m/rad] (a '
        'spring-applied holding brake; 0 = damping only).', minimum=0.0)
    lease = params.number(node, 'liveliness_lease_s', qos.default_lease_s(clock_mode),
                          'Liveliness lease of the slaves\' heartbeats [s] (default '
                          f'{qos.LEASE_S:g} in real time, {qos.LOCKSTEP_LEASE_S:g} in '
                          'lockstep).', strictly_positive=True)
    grace = params.number(node, 'lockstep_grace_s', LOCKSTEP_GRACE_S,
                          'Lockstep: a slave silent this long [s, wall] is lost (sim time '
                          'stands still meanwhile, so waiting is safe).', minimum=0.0)
    wait_for = params.integer(
        node, 'wait_for_subscribers', 0,
        'Lockstep: publish step 0 only once /joint_states has this many subscribers '
        '(slaves + master + recorder), so nobody misses the start.')
    wait_for_nodes = params.string_list(
        node, 'wait_for_nodes', [],
        'Also wait until each of these nodes (by name) subscribes to the joint states, on '
        'either topic: a reader a killed process left on the graph (until its lease ends) '
        'raises the count, not the name of a node still missing.')
    slave_format = expected_writer(node, 'slave_name_format', '{joint}_slave',
                                   "A joint's effort command ({joint} is replaced)")
    if slave_format and '{joint}' not in slave_format:
        raise ConfigError(src, 'slave_name_format', 'a format containing {joint}, or empty',
                          slave_format)
    probe_output = params.text(node, 'probe_output', '',
                               'Write the loop-timing samples (.npz) here at exit '
                               '(benchmark); empty = do not.')
    links = params.choice(
        node, 'links', 'rigid', ('rigid', 'flexible'),
        'rigid: rigid joints, the rotor inertia reflected onto the link (Eq. 14); flexible: '
        'each joint a two-mass system, the motor side coupled to the link by a torsional '
        'spring whose resonance at the largest link inertia is the record\'s omega_res '
        '(Eq. 36); the encoders read the motor side (docs/flexible-links.md).')
    zeta_s = params.number(node, 'structural_damping_ratio', 0.02,
                           'links: flexible: damping ratio of the joint springs at the largest '
                           'link inertia, c = 2 zeta_s sqrt(k M_max).', minimum=0.0)
    substeps = params.integer(node, 'flexible_substeps', 2,
                              'links: flexible: physics sub-steps per step (the stiff two-mass '
                              'modes: omega h < 0.5 at 2 for the leg at rest).', minimum=1)
    base = params.choice(
        node, 'base', 'fixed', ('fixed', 'planarized', 'floating'),
        'fixed: the pelvis bolted in the air (no ground); planarized: on a planarizer, the '
        'pelvis free in x, z and pitch, held in y, roll and yaw; floating: a free 6-DoF '
        'pelvis. planarized and floating stand on a ground plane and publish the IMU, the '
        'foot wrenches and the ground truth (docs/walking.md).')
    if base != 'fixed' and links != 'rigid':
        raise ConfigError(src, 'links', f"'rigid' with base: {base}", links)
    friction = params.number(node, 'ground_friction', 0.8,
                             'base: planarized/floating: lateral friction coefficient mu of '
                             'the sole-ground contact.', minimum=0.0)
    settle = params.number(node, 'ground_settle_s', 0.2,
                           'base: planarized/floating: before step 0, let the robot settle '
                           'onto its soles this long [s of sim time] with every joint held '
                           'at initial_positions.', minimum=0.0)
    pushes = _pushes(node, src, base)
    return SimSettings(
        driven=tuple(driven), clock_mode=clock_mode, dt_s=dt,
        initial_positions_rad=tuple(initial), gui=gui, rotor_model=rotor,
        quantise_encoders=quantise, position_noise_rad=pos_noise,
        velocity_noise_rad_s=vel_noise, noise_seed=seed, clock_period_steps=clock_period,
        task_state_period_steps=task_state_period, resend_period_s=resend,
        resend_max_s=resend_max, max_steps=max_steps, command_timeout_s=command_timeout,
        brake_damping_nm_s_rad=brake_damping, brake_stiffness_nm_rad=brake_stiffness,
        lease_s=lease, lockstep_grace_s=grace, wait_for_subscribers=wait_for,
        wait_for_nodes=tuple(wait_for_nodes), probe_output=probe_output,
        slave_name_format=slave_format, links=links,
        structural_damping_ratio=zeta_s, flexible_substeps=substeps, base=base,
        ground_friction=friction, ground_settle_s=settle, pushes=pushes, robot=robot)


def _pushes(node: Node, src: str, base: str) -> tuple:
    """The push parameters: parallel lists, one entry per push (docs/walking.md)."""
    lists = [params.number_list(node, name, [0.0], text) for name, text in (
        ('push_start_s', 'base: planarized/floating: pushes on the pelvis, their start [s of '
         'sim time], one entry per push.'),
        ('push_duration_s', 'Each push\'s duration [s].'),
        ('push_force_n', 'Each push\'s horizontal force at the pelvis\'s centre of mass [N] '
         '(0: no push; the default [0.0] is none).'),
        ('push_direction_deg', 'Each push\'s heading in the world [deg]: 0 = +x (forward), '
         '90 = +y (to the left).'))]
    schedule = push_schedule(*lists, source=src)
    if schedule and base == 'fixed':
        raise ConfigError(src, 'push_force_n', "no push with base: fixed (nothing moves the "
                          "pelvis there)", lists[2])
    return schedule.pushes
