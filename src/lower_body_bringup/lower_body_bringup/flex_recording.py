"""The series of a flexible-joint study, read from a run's recording (docs/flexible-links.md).

A run's MCAP file holds what the sim published: ``/joint_states`` (the encoders: the motor
side θ_m, quantised, and its unquantised speed θ̇_m) and, with ``links: flexible``,
``/lower_body/link_states`` (the link side q, q̇ and the spring torque τ_s of the same
state); and each slave's servo state (desired motion, reading, current, voltage). The true
motor angle follows from the spring's law, θ_m = q + (τ_s − c (θ̇_m − q̇)) / k, so the
vibration of the link against the motor is measured below the encoder's resolution.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lower_body_bringup.report import iter_messages, servo_series
from lower_body_msgs_py import topics
from lower_body_msgs_py.cdr import JointStateView
from lower_body_msgs_py.joints import ALL_JOINTS
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray


@dataclass(frozen=True)
class StateSeries:
    """One JointState topic of a recording: a row per distinct stamp (a re-sent step
    once), in time order; columns in ``names`` order."""

    stamp_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    names: tuple[str, ...]


def read_states(path: str | Path, topic: str) -> StateSeries:
    """Every distinct step of the JointState ``topic`` in the recording at ``path``."""
    return _states([m.data for _s, _c, m in iter_messages(path, [topic])])


def _states(messages: list[bytes]) -> StateSeries:
    """The series of serialized JointState ``messages`` (log order): the first of each
    stamp, in time order. Read in place (:class:`~lower_body_msgs_py.cdr.JointStateView`:
    the values bit for bit, several times faster than deserializing)."""
    rows: dict[int, tuple] = {}
    names: tuple[str, ...] = ()
    layout: dict = {}
    for raw in messages:
        msg = JointStateView(raw, layout)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp not in rows:
            rows[stamp] = (np.array(msg.position), np.array(msg.velocity),
                           np.array(msg.effort))
        names = tuple(msg.name)
    stamps = sorted(rows)

    def column(k: int) -> np.ndarray:
        return np.array([rows[s][k] for s in stamps], dtype=float).reshape(len(stamps), -1)

    return StateSeries(np.array(stamps, dtype=np.int64), column(0), column(1), column(2), names)


def motor_angle(links: StateSeries, encoders: StateSeries, stiffness_nm_rad: np.ndarray,
                damping_nm_s_rad: np.ndarray) -> np.ndarray:
    """θ_m = q + (τ_s − c (θ̇_m − q̇)) / k per row and joint (rows of the same stamps in
    both series; k and c per column; columns with k = 0 get q)."""
    k = np.asarray(stiffness_nm_rad, float)
    c = np.asarray(damping_nm_s_rad, float)
    sprung = k > 0
    deflection = np.zeros_like(links.position)
    deflection[:, sprung] = ((links.effort[:, sprung]
                              - c[sprung] * (encoders.velocity[:, sprung]
                                             - links.velocity[:, sprung])) / k[sprung])
    return links.position + deflection


@dataclass(frozen=True)
class StudySeries:
    """A run's aligned series, rows: the steps every source has, columns: ``joints``."""

    joints: tuple[str, ...]
    t_s: np.ndarray
    desired_rad: np.ndarray
    motor_rad: np.ndarray     # θ_m (link units), true value; the link angle on a rigid sim
    link_rad: np.ndarray      # q; the encoder reading on a rigid sim (it publishes no more)
    encoder_rad: np.ndarray   # /joint_states: what the slaves read
    current_a: np.ndarray
    voltage_v: np.ndarray
    saturated: np.ndarray
    #: Wall time [ns] the recorder wrote the first and the last /joint_states at.
    recorded_ns: tuple[int, int] = (0, 0)


def read_study(path: str | Path, joints, flexible: bool, stiffness_nm_rad=None,
               damping_nm_s_rad=None) -> StudySeries:
    """The series of ``joints`` from the recording at ``path``. ``flexible``: the sim
    published its link side, with the springs' k and c (``ALL_JOINTS`` order)."""
    joints = tuple(joints)
    # one pass over the recording, the topics read here only, in the order written
    wanted = {topics.JOINT_STATES: [], topics.LINK_STATES: [],
              **{topics.state(j): [] for j in joints}}
    written = []
    for _schema, channel, message in iter_messages(path, list(wanted), log_time_order=False):
        wanted[channel.topic].append(message.data)
        if channel.topic == topics.JOINT_STATES:
            written.append(message.log_time)
    reports = servo_series({j: [deserialize_message(raw, Float64MultiArray).data
                              for raw in wanted[topics.state(j)]]
                          for j in joints if wanted[topics.state(j)]})
    missing = [j for j in joints if j not in reports]
    if missing:
        raise ValueError(f'{path}: no servo state of {missing}')
    encoders = _states(wanted[topics.JOINT_STATES])
    cols = [encoders.names.index(j) for j in joints]
    links = _states(wanted[topics.LINK_STATES]) if flexible else None
    if flexible and (not links.stamp_ns.size or links.names != encoders.names):
        raise ValueError(f'{path}: no link states recorded, or of other joints')
    # the servo state stamped t answers the reading stamped t: the steps every source has
    servo_ns = [np.rint(reports[j].t_s * 1e9).astype(np.int64) for j in joints]
    common = encoders.stamp_ns
    for s in [*servo_ns, *((links.stamp_ns,) if flexible else ())]:
        common = np.intersect1d(common, s)
    e_rows = np.searchsorted(encoders.stamp_ns, common)
    encoder = encoders.position[e_rows]
    if flexible:
        l_rows = np.searchsorted(links.stamp_ns, common)
        sub = StateSeries(common, links.position[l_rows], links.velocity[l_rows],
                          links.effort[l_rows], links.names)
        enc = StateSeries(common, encoder, encoders.velocity[e_rows],
                          encoders.effort[e_rows], encoders.names)
        k = np.asarray(stiffness_nm_rad, float)[[ALL_JOINTS.index(n) for n in links.names]]
        c = np.asarray(damping_nm_s_rad, float)[[ALL_JOINTS.index(n) for n in links.names]]
        motor, link = motor_angle(sub, enc, k, c), sub.position
    else:
        motor = link = encoder

    def servo(attr: str) -> np.ndarray:
        out = []
        for j, s in zip(joints, servo_ns, strict=True):
            out.append(getattr(reports[j], attr)[np.searchsorted(s, common)])
        return np.column_stack(out)

    return StudySeries(joints, common * 1e-9, servo('desired_rad'), motor[:, cols],
                       link[:, cols], encoder[:, cols], servo('current_a'),
                       servo('voltage_v'), servo('saturated'),
                       (min(written), max(written)) if written else (0, 0))
