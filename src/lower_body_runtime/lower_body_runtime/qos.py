"""The QoS profile of every topic, defined once.

Control topics are published RELIABLE (what ROS tools, robot_state_publisher and the
recorder expect); history depth covers bursts. The control loop itself reads the 1 kHz
streams (``/joint_states``, effort commands) with :data:`LOOP_READER`, BEST_EFFORT: see
there. ``/clock`` uses the profile rclpy's TimeSource subscribes with.
"""
from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

#: /joint_states, set-points, effort commands, servo states.
CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

#: How the servo loop subscribes to the 1 kHz streams (/joint_states in the slaves and the
#: master, effort commands in the sim). A RELIABLE writer serves a BEST_EFFORT reader without
#: acknowledgements, while reliable readers of the same topic (the recorder, ROS tools) keep
#: reliable delivery. For control, the newest sample beats a complete history: a reliable
#: reader delivers in order, so one lost datagram held every later sample back until its
#: repair (a heartbeat period, 20 ms), far longer than the 1 ms the sample was worth; best
#: effort skips it and the next step's sample arrives on time. Lockstep repairs a loss
#: itself: the sim re-sends a step nobody answered (``resend_period_s``) and the slaves and
#: the master answer a re-sent step again, identically.
#:
#: Depth 1 for the same reason: a reader that fell behind (a starved core in real time)
#: takes the newest step, not a queue of stale ones, each answered too late to matter. In
#: lockstep at most one new step is in flight per topic (the sim waits for its answers), so
#: nothing the loop needs is overwritten.
LOOP_READER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)

#: What rclpy's TimeSource subscribes /clock with (time_source.py): best effort, depth 1.
CLOCK = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)

DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE)

TRAJECTORY = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE)

#: robot_description: latched like robot_state_publisher's.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The start each node announces (lower_body_runtime.duplicates): latched, so a node that
#: starts later hears every node already running; the reader keeps one sample per writer
#: (an unkeyed topic holds every writer's samples in one history).
NAME_CLAIM_WRITER = LATCHED
NAME_CLAIM_READER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=64,
                               reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: /tf: what tf2_ros's TransformBroadcaster offers (reliable, volatile, depth 100).
TF = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def tf_static(depth: int = 1) -> QoSProfile:
    """/tf_static: latched like tf2_ros's StaticTransformBroadcaster (depth 1 for one
    TFMessage; the TransformStamped fallback needs one slot per static frame)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(1, depth),
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def supervised(lease_s: float) -> QoSProfile:
    """CONTROL plus MANUAL_BY_TOPIC liveliness with a lease of ``lease_s``.

    Used on the topics whose publisher's health matters (the master's set-points, each
    slave's heartbeat). The publisher asserts liveliness from its control loop (every
    publish, and a wall-clock timer while it waits), so a killed, frozen or hung node is reported
    lost one lease after its last assertion; AUTOMATIC liveliness would only notice a dead
    process. Subscribers requesting the same lease get a liveliness-changed event.
    """
    return QoSProfile(history=CONTROL.history, depth=CONTROL.depth,
                      reliability=CONTROL.reliability, durability=CONTROL.durability,
                      liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
                      liveliness_lease_duration=Duration(nanoseconds=round(lease_s * 1e9)))


def master_state_reader(lockstep: bool) -> QoSProfile:
    """How the master reads the joint states: :data:`LOOP_READER` in real time (the newest);
    in lockstep reliable, keep last 100, i.e. every state in order.

    The master plans a period ahead (``setpoint_lookahead``), so in lockstep the sim runs on
    past a task tick while the master works on it, and the set-points of a period come from
    the state of the tick before. A tick's state lost or overwritten would make the master
    plan from a later one: another ctc feed-forward than the lossless run's. Reliable and
    deep enough for a task period of steps, the master sees every tick's state, so lockstep
    stays bit-identical under loss; a repair only delays the master, and the slaves wait
    for its set-points as for any late ones.
    """
    if not lockstep:
        return LOOP_READER
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def setpoint_writer(lease_s: float, lockstep: bool) -> QoSProfile:
    """How the master publishes the set-points: :func:`supervised` in real time;
    :data:`CONTROL` with AUTOMATIC liveliness in lockstep.

    In lockstep a slave judges a lost master by the set-point it waits for
    (``lockstep_wait_timeout_s``; sim time stands still meanwhile) and ignores the master's
    liveliness, which would make runs on a loaded machine differ. A write on a
    MANUAL_BY_TOPIC writer costs more CPU than on a plain one, five writes per task period,
    for an assertion nobody used.
    """
    return supervised(lease_s) if not lockstep else _lockstep_setpoints(CONTROL.reliability)


def _lockstep_setpoints(reliability: ReliabilityPolicy) -> QoSProfile:
    """:data:`CONTROL` with ``reliability`` and AUTOMATIC liveliness (no lease)."""
    return QoSProfile(history=CONTROL.history, depth=CONTROL.depth, reliability=reliability,
                      durability=CONTROL.durability, liveliness=LivelinessPolicy.AUTOMATIC)


def setpoint_reader(lease_s: float, lockstep: bool) -> QoSProfile:
    """How a slave reads its set-points: :func:`supervised` in real time; in lockstep best
    effort, with no liveliness requested (:func:`setpoint_writer`).

    Lockstep repairs a loss itself: the sim re-sends the step and the master answers it with
    its cached set-points. A reliable reader delivers in order, so it held that re-send back
    until Fast DDS repaired the lost original at a writer heartbeat, which under heavy loss
    can take seconds. Best effort takes the re-send as it comes (a lockstep slave ignores
    the master's liveliness, so none is requested; MANUAL_BY_TOPIC liveliness would work on
    a best-effort reader of a reliable writer too, as long as the writes assert it). In real
    time nothing is re-sent and DDS's repair is the only one, so the reader stays reliable
    there (best effort made no clear difference, so the behaviour real time was validated
    with is kept). The writer stays reliable for the recorder and ROS tools.
    """
    return (supervised(lease_s) if not lockstep
            else _lockstep_setpoints(ReliabilityPolicy.BEST_EFFORT))


#: Default liveliness lease of the supervised topics in real time [s]: a killed, frozen or
#: hung node is reported one lease after its last assertion, while the robot moves.
LEASE_S = 0.05
#: Default lease in lockstep [s]. Sim time stands still while a slave is silent (the barrier
#: waits), and the sim and the master declare a silent slave lost only ``lockstep_grace_s``
#: (2 s of wall time) after its lease lapsed, at the same sim step whatever the lease: a
#: longer one only adds to that wall time. It needs a fifth of the heartbeats, and each
#: assertion costs CPU all over the stack (the writer's send to the sim and the master,
#: their receipt).
LOCKSTEP_LEASE_S = 0.25


def default_lease_s(clock_mode: str) -> float:
    """The ``liveliness_lease_s`` default of a node in ``clock_mode`` (every node of a
    stack must use the same lease: a writer offering a longer one than its reader requests
    does not match)."""
    return LOCKSTEP_LEASE_S if clock_mode == 'lockstep' else LEASE_S
