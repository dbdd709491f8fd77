"""The master's parameters: declared once, validated, turned into frozen settings."""
from __future__ import annotations

from dataclasses import dataclass

from lower_body_control.gait import GaitParams, GaitTask
from lower_body_control.ground_walk import GroundWalkParams, walk_table
from lower_body_control.link_compensation import LINK_COMPENSATIONS
from lower_body_control.planner import ServoModel
from lower_body_description.limits import JointLimits, load_joint_limits
from lower_body_msgs_py import topics
from lower_body_msgs_py.errors import ConfigError, InvalidInputError
from lower_body_msgs_py.joints import PAPER, Robot
from lower_body_msgs_py.rates import MAX_SETPOINT_VALIDITY_S, MIN_TASK_RATE_HZ, TASK_RATE_HZ
from lower_body_runtime import params, qos
from lower_body_runtime.supervision import LOCKSTEP_GRACE_S
from rclpy.node import Node

TASKS = ('paper', 'walk', 'turn', 'ground_walk', 'hold', 'none')

# How far the master believes the joint states' stamps (lower_body_master.stamps,
# lower_body_master.task_tick); see docs/supervision.md, "Inputs the master refuses".
#: Lockstep: how far [s, sim time] a state may lie beyond the step in flight (the newest
#: state accepted, or the end of the set-points already sent, whichever is later).
LOCKSTEP_STAMP_TOLERANCE_S = 0.1
#: Real time: how far [s] a state may lie beyond the node's clock (beyond the first state
#: accepted plus the steady time elapsed since it; before it, beyond the ROS clock).
REALTIME_STAMP_TOLERANCE_S = 0.5
#: Consecutive states beyond that bound, each at or after the one before and within the
#: tolerance of it, after which the stream is believed (it moved on while the master did
#: not follow: no other state came in between).
STREAM_CONFIRM_STATES = 10
#: The largest gap [task periods] between two ticks that keeps the tick grid of the first
#: tick; after a longer one the grid restarts at the state (lower_body_master.task_tick).
MAX_CATCH_UP_PERIODS = 200
#: The ground walk's CoM-ZMP feedback gains (k_zmp, k_com) [1/s] (docs/walking.md: tried
#: (1, 3), (2, 6), (4, 10) on the planarizer; (1, 3) gave the widest ZMP margins).
ZMP_FEEDBACK = (1.0, 3.0)
#: The same gains of the free 3-D walk in ctc (W2, robot ankle_roll; docs/walking.md: with
#: (1, 3) its stance feet slipped up to 20 mm in the turn, with (2, 6) under 3 mm; ppd keeps
#: (1, 3), with which it slipped less).
ZMP_FEEDBACK_W2_CTC = (2.0, 6.0)
#: The swing sole's clearance [m] of the free 3-D walk (W2; docs/walking.md: at the W1's
#: 0.04 m the ppd walk lost its heading and fell after 15 steps, at 0.05 m it walked).
W2_CLEARANCE_M = 0.05
#: A refused input of one kind is logged at most once per this period [s, wall time]; its
#: count and last reason are on /diagnostics (lower_body_master.rejections).
REJECTION_LOG_PERIOD_S = 1.0


@dataclass(frozen=True)
class MasterSettings:
    """Validated settings of the master node."""

    joints: tuple[str, ...]
    mode: str
    clock_mode: str
    task: str
    task_period_ns: int
    autostart: bool
    exit_when_done: bool
    settle_s: float
    duration_s: float
    limits: dict[str, JointLimits]
    servo_model: ServoModel
    dynamics: object | None
    lease_s: float
    lockstep_grace_s: float
    brake_after_s: float
    slave_name_format: str
    gait: GaitParams
    turn_time_s: float
    setpoint_lookahead: int
    joint_states_topic: str
    ground_walk: GroundWalkParams | None = None
    base: str = 'fixed'
    phase_reset: bool = False
    zmp_feedback: tuple[float, float] | None = None  # (k_zmp, k_com) [1/s], or off
    link_compensation: str = 'none'
    compensation: object | None = None  # a SagCompensation with link_compensation 'sag'
    robot: Robot = PAPER


def declare_and_load(node: Node) -> MasterSettings:
    """Declare every master parameter and build the validated settings."""
    src = f'parameters of node {node.get_fully_qualified_name()}'
    robot = params.robot(node)  # ankle_roll: tasks ground_walk, hold, none
    joints = tuple(params.string_list(node, 'joints', list(robot.leg_joints('right')),
                                      'Joints driven by slaves.'))
    bad = [j for j in joints if j not in robot.all_joints]
    if bad or not joints or len(set(joints)) != len(joints):
        raise ConfigError(src, 'joints', f'distinct names from {list(robot.all_joints)}',
                          list(joints))
    mode = params.choice(node, 'mode', 'ppd', ('ppd', 'ctc'),
                         'ppd: independent joints; ctc: computed-torque feed-forward shares.')
    clock_mode = params.choice(node, 'clock_mode', 'lockstep', ('lockstep', 'realtime'),
                               'Must match the sim and the slaves.')
    task = params.choice(node, 'task', 'paper', TASKS,
                         'paper: the 5-s experiment; walk: the gait; turn: walk with a '
                         'sudden turn at turn_time_s; ground_walk: walk on the ground (sim '
                         'base planarized or floating; both legs); hold: stay; none: wait '
                         'for a trajectory.')
    rate = params.number(node, 'task_rate_hz', TASK_RATE_HZ, 'Set-point rate [Hz].',
                         strictly_positive=True)
    if rate < MIN_TASK_RATE_HZ:  # a set-point is valid one period; slaves bound validity
        raise ConfigError(src, 'task_rate_hz', f'at least {MIN_TASK_RATE_HZ:g} Hz (a set-point '
                          f'may be valid for at most {MAX_SETPOINT_VALIDITY_S:g} s)', rate)
    period_ns = round(1e9 / rate)
    if period_ns % 1_000_000 and clock_mode == 'lockstep':
        raise ConfigError(src, 'task_rate_hz', 'a rate whose period is a whole number of '
                          'milliseconds (lockstep ticks on the 1 ms sim grid)', rate)
    lookahead = params.integer(
        node, 'setpoint_lookahead', 1,
        'Task periods the master plans ahead: at the tick at t it sends the set-points for '
        '[t + L·T, t + (L+1)·T), so they are at the slaves before they are due and no servo '
        'tick waits for the master (1 hides one period of latency; 0: each period\'s '
        'set-points leave at its own tick and the slaves wait for them).', minimum=0)
    if lookahead > 4:
        raise ConfigError(src, 'setpoint_lookahead', 'at most 4 periods (a slave keeps 8 '
                          'set-points)', lookahead)
    states_topic = params.text(
        node, 'joint_states_topic', topics.JOINT_STATES,
        f'Where the master reads the joint states: {topics.JOINT_STATES} (every step), or '
        f'{topics.TASK_JOINT_STATES} when the sim publishes them there at the task rate '
        '(its task_state_period_steps; the launcher sets both).', required=True)
    autostart = params.flag(node, 'autostart', True, 'Start the task at the first joint state.')
    exit_when_done = params.flag(node, 'exit_when_done', False,
                                 'Shut down once the task is done and settled, or once a lost '
                                 'slave stopped it and the slaves are braked (exit code 1).')
    settle = params.number(node, 'settle_s', 0.2, 'Hold time after the task ends [s].',
                           minimum=0.0)
    duration = params.number(node, 'duration_s', 5.0, 'Duration of the paper experiment [s].',
                             strictly_positive=True)
    omega_n = params.number(node, 'natural_frequency_rad_s', 0.0,
                            'Slaves\' ω_n for the ctc split (0 = designed).', minimum=0.0)
    zeta = params.number(node, 'damping_ratio', 1.0, 'Slaves\' ζ.', strictly_positive=True)
    if robot is not PAPER and task in ('paper', 'walk', 'turn'):
        raise ConfigError(src, 'task', f"ground_walk, hold or none with robot {robot.name} "
                          '(the fixed-base tasks are the paper robot\'s)', task)
    gait, turn_time = _declare_gait(node, tuple(j for j in joints if j in PAPER.all_joints))
    ground_walk = _declare_ground_walk(node, joints, task, gait.period_s, period_ns, robot)
    base = params.choice(node, 'base', 'fixed', ('fixed', 'planarized', 'floating'),
                         "The sim's base (its parameter 'base'): on the ground the walk's "
                         'ctc feed-forward comes from the planarized model, with the contact '
                         'wrenches that ground_contacts names.')
    contacts = params.choice(node, 'ground_contacts', 'planned', ('planned', 'measured'),
                             "Task 'ground_walk', ctc: the contact wrenches of the feed-forward "
                             "(the floating-base model's): the walking pattern's, or the foot "
                             'sensors\' (one task period old).')
    phase_reset = params.flag(node, 'touchdown_phase_reset', True,
                              "Task 'ground_walk': re-synchronise the gait's phase (the "
                              "pattern's clock) with each touchdown the foot wrenches report.")
    gains = ZMP_FEEDBACK_W2_CTC if robot is not PAPER and mode == 'ctc' else ZMP_FEEDBACK
    k_zmp = params.number(node, 'zmp_feedback_k_zmp', gains[0],
                          "Task 'ground_walk': the CoM-ZMP feedback's ZMP gain [1/s] (both "
                          'gains 0: off).', minimum=0.0)
    k_com = params.number(node, 'zmp_feedback_k_com', gains[1],
                          "Task 'ground_walk': the CoM-ZMP feedback's CoM gain [1/s], "
                          'above the ZMP gain.', minimum=0.0)
    zmp_feedback = None
    if k_zmp > 0.0 or k_com > 0.0:
        from lower_body_control.walking.stabilizer import ZmpFeedback
        try:
            ZmpFeedback(k_zmp, k_com)
        except InvalidInputError as err:
            raise ConfigError(src, 'zmp_feedback_k_zmp/zmp_feedback_k_com',
                              'k_com > k_zmp > 0', str(err)) from None
        zmp_feedback = (k_zmp, k_com)
    if task == 'ground_walk' and base == 'fixed':
        raise ConfigError(src, 'base', "planarized or floating for task 'ground_walk' (it "
                          'walks on the ground)', base)
    lease = params.number(node, 'liveliness_lease_s', qos.default_lease_s(clock_mode),
                          'Liveliness lease of the set-points and of the slaves\' states [s] '
                          f'(default {qos.LEASE_S:g} in real time, {qos.LOCKSTEP_LEASE_S:g} in '
                          'lockstep).', strictly_positive=True)
    brake_after = params.number(node, 'brake_after_s', 0.5,
                                'A lost slave: hold every joint this long [s, sim time], then '
                                'deactivate (brake) all slaves.', minimum=0.0)
    grace = params.number(node, 'lockstep_grace_s', LOCKSTEP_GRACE_S,
                          'Lockstep: a slave silent this long [s, wall] is lost (sim time '
                          'stands still meanwhile).', minimum=0.0)
    name_format = params.text(node, 'slave_name_format', '{joint}_slave',
                              'Node name of each slave ({joint} is replaced).')
    if '{joint}' not in name_format:
        raise ConfigError(src, 'slave_name_format', 'a format containing {joint}', name_format)
    link_compensation = params.choice(
        node, 'link_compensation', 'none', LINK_COMPENSATIONS,
        'none: the set-points carry q_d (the paper); sag: the motor reference '
        'q_d + g(q_d)/k that puts the link of an elastic joint (stiffness k, as the flexible '
        'sim builds it) on q_d against gravity; ppd only.')
    if link_compensation != 'none' and mode == 'ctc':
        raise ConfigError(src, 'link_compensation', "'none' with mode ctc (its rigid-body law "
                          'assumes stiff joints; docs/flexible-links.md)', link_compensation)
    dynamics = compensation = None
    if mode == 'ctc' and task == 'ground_walk':
        from lower_body_control.walking.ground_dynamics import ground_inverse_dynamics
        dynamics = ground_inverse_dynamics(base, contacts, robot)
    elif mode == 'ctc':
        from lower_body_control.dynamics import RigidBodyDynamics
        dynamics = RigidBodyDynamics.from_urdf(robot=robot)
    if link_compensation == 'sag':  # its own model (a Pinocchio Data per user)
        from lower_body_control.dynamics import RigidBodyDynamics
        from lower_body_control.link_compensation import SagCompensation
        compensation = SagCompensation(joints, RigidBodyDynamics.from_urdf())
    return MasterSettings(joints=joints, mode=mode, clock_mode=clock_mode, task=task,
                          task_period_ns=period_ns, autostart=autostart,
                          exit_when_done=exit_when_done, settle_s=settle, duration_s=duration,
                          limits=load_joint_limits(robot=robot),
                          servo_model=ServoModel.of_slaves(joints, mode, omega_n, zeta,
                                                           robot),
                          dynamics=dynamics, gait=gait, turn_time_s=turn_time, lease_s=lease,
                          brake_after_s=brake_after, slave_name_format=name_format,
                          lockstep_grace_s=grace, setpoint_lookahead=lookahead,
                          joint_states_topic=states_topic, ground_walk=ground_walk, base=base,
                          phase_reset=phase_reset, zmp_feedback=zmp_feedback,
                          link_compensation=link_compensation, compensation=compensation,
                          robot=robot)


def _declare_ground_walk(node: Node, joints: tuple[str, ...], task: str, gait_period_s: float,
                         period_ns: int, robot: Robot) -> GroundWalkParams | None:
    """The ground walk's parameters (task 'ground_walk'); its IK is solved here, before the
    node spins, so that the task's ticks only read it (lower_body_control.ground_walk)."""
    steps = params.integer(node, 'walk_steps', GroundWalkParams.n_steps,
                           "Task 'ground_walk': steps before the closing step.", minimum=1)
    length = params.number(node, 'step_length_m', GroundWalkParams.step_length_m,
                           "Task 'ground_walk': step length [m].", minimum=0.0)
    free = robot is not PAPER  # W2: free in 3-D (docs/walking.md); the paper robot: W1
    clearance = params.number(node, 'swing_clearance_m',
                              W2_CLEARANCE_M if free else GroundWalkParams.clearance_m,
                              "Task 'ground_walk': the swing sole's height at mid-flight [m] "
                              f'(default {GroundWalkParams.clearance_m} on the paper robot, '
                              f'{W2_CLEARANCE_M} on the ankle_roll one).', minimum=0.0)
    lateral = params.flag(node, 'lateral_sway', free or GroundWalkParams.lateral,
                          "Task 'ground_walk': sway the CoM over the stance foot (default "
                          'false on the paper robot, for the planarizer, which holds the '
                          'pelvis laterally; true on the ankle_roll one).')
    turn = params.number(node, 'walk_turn_rad', GroundWalkParams.turn_rad,
                         "Task 'ground_walk': a change of heading [rad, + to the left] "
                         'spread over walk_turn_steps steps (the hip yaws turn the legs; '
                         'base floating: the planarizer holds the yaw).')
    turn_first = params.integer(node, 'walk_turn_first_step', GroundWalkParams.turn_first_step,
                                "Task 'ground_walk': the first step of the turn (1 = the "
                                'first step).', minimum=1)
    turn_steps = params.integer(node, 'walk_turn_steps', GroundWalkParams.turn_steps,
                                "Task 'ground_walk': steps the turn is spread over (0 = the "
                                'whole walk).', minimum=0)
    if task != 'ground_walk':
        return None
    src = f'parameters of node {node.get_fully_qualified_name()}'
    if sorted(joints) != sorted(robot.all_joints):
        raise ConfigError(src, 'joints', f"both legs (all {len(robot.all_joints)} joints) for "
                          "task 'ground_walk'", list(joints))
    try:
        walk = GroundWalkParams(gait_period_s=gait_period_s, n_steps=steps,
                                step_length_m=length, clearance_m=clearance, lateral=lateral,
                                dt_s=period_ns * 1e-9, robot=robot.name, turn_rad=turn,
                                turn_first_step=turn_first, turn_steps=turn_steps)
        walk_table(walk)
    except InvalidInputError as err:
        raise ConfigError(src, 'walk_steps/step_length_m/swing_clearance_m/gait_period_s',
                          'a walk within the legs\' reach and limits', str(err)) from None
    return walk


def _declare_gait(node: Node, joints: tuple[str, ...]) -> tuple[GaitParams, float]:
    """The walk's parameters (tasks 'walk' and 'turn'); ``gait_period_s`` may change at run
    time (the CPG blends to it)."""
    period = params.number(node, 'gait_period_s', 0.8, 'Gait period [s] (paper: 0.8 s); '
                           'may be changed while walking.', strictly_positive=True)
    cycles = params.integer(node, 'walk_cycles', 6, 'Gait cycles of a walk (ramps included), '
                            'used when walk_duration_s is 0.', minimum=2)
    duration = params.number(node, 'walk_duration_s', 0.0, 'Walk duration [s] (0: '
                             'walk_cycles periods).', minimum=0.0)
    ramp = params.number(node, 'gait_ramp_s', 0.0, 'Start and stop blend from/to standing '
                         '[s] (0: one gait period).', minimum=0.0)
    g = GaitParams(
        period_s=period, duration_s=duration or cycles * period, ramp_s=ramp or period,
        step_amplitude=params.number(node, 'step_amplitude', GaitParams.step_amplitude,
                                     'Scale of the human gait angles (1 = Perry & Burnfield).',
                                     minimum=0.0),
        coupling_rad_s=params.number(node, 'cpg_coupling_rad_s', GaitParams.coupling_rad_s,
                                     'CPG anti-phase coupling K [rad/s].', minimum=0.0),
        period_blend_s=params.number(node, 'period_blend_s', GaitParams.period_blend_s,
                                     'Blend time of a gait period change [s].',
                                     strictly_positive=True),
        turn_amplitude_rad=params.number(node, 'turn_amplitude_rad',
                                         GaitParams.turn_amplitude_rad,
                                         'Hip-yaw excursion of a sudden turn [rad].'),
        turn_duration_s=params.number(node, 'turn_duration_s', GaitParams.turn_duration_s,
                                      'Sudden turn: rise + hold + fall [s].',
                                      strictly_positive=True),
        turn_leg=params.choice(node, 'turn_leg', GaitParams.turn_leg, ('right', 'left', 'both'),
                               'Leg(s) whose hip yaw turns.'))
    src = f'parameters of node {node.get_fully_qualified_name()}'
    if g.duration_s < 2 * g.ramp_s:
        raise ConfigError(src, 'walk_duration_s', f'at least two ramps ({2 * g.ramp_s} s)',
                          g.duration_s)
    turn_time = params.number(node, 'turn_time_s', 1.6, "Task 'turn': when the turn starts "
                              '[s after the walk starts].', minimum=0.0)
    try:
        GaitTask(joints, g, limits=load_joint_limits())
    except InvalidInputError as err:
        raise ConfigError(src, 'step_amplitude/gait_period_s/turn_amplitude_rad',
                          'a gait within the joint limits', str(err)) from None
    return g, turn_time
