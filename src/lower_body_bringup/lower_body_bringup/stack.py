"""What a run of the stack is: which nodes, with which parameters.

One description (:class:`StackSpec`) feeds both the launcher (one process per node, the
parameters as ``--ros-args -p`` arguments) and the in-process runner (one executor), so the
two start exactly the same graph.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from lower_body_control.gait import start_posture
from lower_body_control.trajectory import paper_experiment
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import PAPER, ROBOTS, robot_named
from lower_body_msgs_py.rates import SIM_DT_S, TASK_RATE_HZ

#: Tasks whose duration_s is the walk's duration (ramps included).
GAIT_TASKS = ('walk', 'turn')
#: The walk on the ground: its length is its steps' (the master's walk_steps), not duration_s.
GROUND_TASKS = ('ground_walk',)
#: The sim's base modes (lower_body_description.base.BASE_MODES).
BASES = ('fixed', 'planarized', 'floating')
#: The recorder holds its /joint_states reader (the sim's start gate) until it hears every
#: other topic of the loop, at most this long [s] (``hold_joint_states_s``).
RECORDER_HOLD_S = 10.0


@dataclass(frozen=True)
class NodeSpec:
    """One node: its role (sim/master/slave/recorder), ROS name, module and parameters."""

    role: str
    name: str
    module: str
    parameters: dict[str, Any]


@dataclass(frozen=True)
class StackSpec:
    """A run: the driven legs, the control mode, clock mode and task (``duration_s``: the
    paper trajectory's or the walk's duration), the sim's base (``fixed``: in the air, as
    always; ``planarized`` or ``floating``: on the ground, docs/walking.md), the robot
    (``paper``: five joints a leg, as always; ``ankle_roll``: six, the W2 walk)."""

    legs: str = 'right'
    mode: str = 'ppd'
    clock_mode: str = 'lockstep'
    task: str = 'paper'
    paper_start: bool = False
    duration_s: float = 5.0
    settle_s: float = 0.2
    record: str | None = None
    exit_when_done: bool = True
    tf: bool = False  # state_publisher: /robot_description, /tf from joint states
    foxglove: bool = False  # live view: Foxglove WebSocket server
    foxglove_port: int = 8765
    #: The master reads the joint states at its task rate from the sim's
    #: ``/lower_body/task_joint_states`` (when the task period is a whole number of sim
    #: steps) instead of waking at every step of ``/joint_states``.
    task_state_feed: bool = True
    #: Real-time mode: SCHED_FIFO at this priority for the 1 kHz loop, the sim and the slaves
    #: (``realtime_priority``, lower_body_runtime.scheduling); 0 keeps the default scheduler.
    #: The master (200 Hz, set-points one period ahead) stays on the default scheduler: under
    #: FIFO too, its burst each task period (trajectory, CTC terms, five set-points) takes the
    #: cores from the 1 kHz path, which then misses many more deadlines.
    #: On top of a recorder, /tf or the live view on 2 cores the loop needs more than the CPU
    #: has: the master gets too little of what is left to send its set-points
    #: (the launcher refuses that combination there, see launcher.check_rt_priority).
    realtime_priority: int = 0
    base: str = 'fixed'
    #: The master's ``link_compensation``: 'none' (set-points carry q_d) or 'sag' (the motor
    #: reference q_d + g(q_d)/k that puts an elastic joint's link on q_d).
    link_compensation: str = 'none'
    #: The robot description (lower_body_msgs_py.joints.ROBOTS); 'paper' adds no parameter.
    robot: str = PAPER.name
    #: role -> parameter overrides; 'slave:<joint>' overrides one slave's (after 'slave').
    extra: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ValueError(f'robot must be one of {tuple(ROBOTS)}, got {self.robot!r}')
        if self.base not in BASES:
            raise ValueError(f'base must be one of {BASES}, got {self.base!r}')
        if self.task in GROUND_TASKS and (self.base == 'fixed' or self.legs != 'both'):
            raise ValueError(f'task {self.task!r} walks on the ground: it needs legs=both and '
                             f'a base planarized or floating, got legs={self.legs!r}, '
                             f'base={self.base!r}')

    @property
    def joints(self) -> tuple[str, ...]:
        """The driven joints."""
        return robot_named(self.robot).joints_for(self.legs)

    @property
    def flexible_links(self) -> bool:
        """The sim's joints are springs (``links: flexible``): it also publishes the link
        side, which the recorder then records."""
        return self.extra.get('sim', {}).get('links', 'rigid') == 'flexible'

    def initial_positions(self) -> list[float]:
        """Where the sim starts: at the task's first desired posture, or at 0
        (``paper_start``: the paper's scenario of joints at 0 while the trajectory starts
        elsewhere)."""
        robot = robot_named(self.robot)
        q0 = [0.0] * len(robot.all_joints)
        if self.task in GAIT_TASKS:  # a walk starts (and ends) standing
            for joint, value in zip(self.joints, start_posture(self.joints)):
                q0[robot.index(joint)] = value
        if self.task in GROUND_TASKS:  # standing, the CoM over the soles
            from lower_body_control.ground_walk import GroundWalkParams
            from lower_body_control.ground_walk import start_posture as ground_start

            q0 = [float(v) for v in ground_start(GroundWalkParams(robot=self.robot))]
        if self.task == 'paper' and not self.paper_start:
            start = paper_experiment(joints=self.joints, duration_s=self.duration_s).sample(0.0)[0]
            for joint, value in zip(self.joints, start):
                q0[robot.index(joint)] = float(value)
        return q0

    def run_info(self) -> dict[str, Any]:
        """What the recording remembers of this run."""
        return {'legs': self.legs, 'joints': list(self.joints), 'mode': self.mode,
                'clock_mode': self.clock_mode, 'task': self.task,
                'paper_start': self.paper_start, 'duration_s': self.duration_s,
                'link_compensation': self.link_compensation,
                **({'base': self.base} if self.base != 'fixed' else {}),
                **({'robot': self.robot} if self.robot != PAPER.name else {})}

    def task_state_period_steps(self) -> int:
        """Sim steps per master task period if the master reads the task-rate feed (0: it
        reads every step of /joint_states)."""
        if not self.task_state_feed:
            return 0
        rate_hz = self.extra.get('master', {}).get('task_rate_hz', TASK_RATE_HZ)
        dt_ns = round(self.extra.get('sim', {}).get('dt_s', SIM_DT_S) * 1e9)
        period_ns = round(1e9 / rate_hz)
        return period_ns // dt_ns if period_ns % dt_ns == 0 else 0

    def nodes(self) -> list[NodeSpec]:
        """Every node of the run, sim first."""
        lockstep = self.clock_mode == 'lockstep'
        joints = list(self.joints)
        n_subscribers = len(joints) + 1 + sum(map(bool, (self.record, self.tf, self.foxglove)))
        # The loop's nodes (master, slaves) run on the stamps of the states they receive,
        # like drives clocked by their sensor: /clock at 100 Hz would wake each of their
        # Python threads only for a diagnostics stamp. The tools, whose clocks stamp what
        # they write, follow /clock.
        common = {'use_sim_time': lockstep}
        loop = {'realtime_priority': self.realtime_priority} if self.realtime_priority else {}
        feed = self.task_state_period_steps()
        robot = {'robot': self.robot} if self.robot != PAPER.name else {}  # paper: as before
        specs = [NodeSpec('sim', 'lower_body_sim', 'lower_body_sim.node', {
            'joints': joints, 'clock_mode': self.clock_mode,
            'initial_positions': self.initial_positions(),
            'wait_for_subscribers': n_subscribers, 'task_state_period_steps': feed, **loop,
            **({'base': self.base} if self.base != 'fixed' else {}),  # fixed: as before
            **robot, **self.extra.get('sim', {})})]
        specs.append(NodeSpec('master', 'master', 'lower_body_master.node', {
            'joints': joints, 'mode': self.mode, 'clock_mode': self.clock_mode,
            'task': self.task, 'duration_s': self.duration_s, 'settle_s': self.settle_s,
            'exit_when_done': self.exit_when_done,
            'joint_states_topic': topics.TASK_JOINT_STATES if feed else topics.JOINT_STATES,
            **({'walk_duration_s': self.duration_s} if self.task in GAIT_TASKS else {}),
            **({'base': self.base} if self.base != 'fixed' else {}),
            **({'link_compensation': self.link_compensation}  # none: as before
               if self.link_compensation != 'none' else {}),
            **robot, **self.extra.get('master', {})}))
        for j in joints:
            specs.append(NodeSpec('slave', f'{j}_slave', 'joint_slave.node', {
                'joint': j, 'mode': self.mode, 'clock_mode': self.clock_mode,
                **loop, **robot, **self.extra.get('slave', {}),
                **self.extra.get(f'slave:{j}', {})}))  # one slave's own overrides
        if self.record:
            specs.append(NodeSpec('recorder', 'recorder', 'lower_body_bringup.recorder',
                                  {**common, 'output': self.record, 'joints': joints,
                                   'run_info': json.dumps(self.run_info()),
                                   'hold_joint_states_s': RECORDER_HOLD_S,
                                   'link_states': self.flexible_links,
                                   **({'ground': True} if self.base != 'fixed' else {}),
                                   **self.extra.get('recorder', {})}))
        if self.tf:
            specs.append(NodeSpec('state_publisher', 'robot_state_publisher',
                                  'lower_body_bringup.state_publisher',
                                  {**common, **self.extra.get('state_publisher', {})}))
        if self.foxglove:
            specs.append(NodeSpec('foxglove', 'foxglove_bridge',
                                  'lower_body_bringup.live_view',
                                  {**common, 'joints': joints, 'port': self.foxglove_port,
                                   **self.extra.get('foxglove', {})}))
        specs[0].parameters['wait_for_nodes'] = [spec.name for spec in specs[1:]]
        return specs
