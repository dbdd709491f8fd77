"""The recording of a ground walk shows the robot walking in the world (Foxglove's 3D panel):
``/robot_description``, the floating base world → pelvis and every link's transform on
``/tf`` and ``/tf_static`` as tf2_msgs/TFMessage, read back from the MCAP file with
mcap-ros2-support and checked against the sim's ground truth.

A short walk (2 steps, ``ppd``, lockstep, on the planarizer) with the recorder and the
state publisher in the process.
"""
from __future__ import annotations

import numpy as np
import pytest
from lower_body_bringup.ground_truth import GroundTruthLog
from lower_body_bringup.inprocess import run_inprocess
from lower_body_bringup.stack import StackSpec
from lower_body_description.paths import urdf_text
from lower_body_msgs_py import topics
from mcap_ros2.reader import read_ros2_messages

pytestmark = pytest.mark.dds

LEASE = {'liveliness_lease_s': 1.0}

@pytest.fixture(scope='module')
def walk(tmp_path_factory):
    path = tmp_path_factory.mktemp('world') / 'recording.mcap'
    spec = StackSpec(legs='both', mode='ppd', task='ground_walk', base='planarized',
                     record=str(path), tf=True,
                     extra={'master': {'walk_steps': 2, **LEASE}, 'slave': LEASE,
                            'sim': LEASE, 'state_publisher': {'publish_frequency': 50.0},
                            'recorder': {'log_time_from_clock': True}})
    logs = {}
    run_inprocess(spec, 300.0, started=lambda _c, nodes: logs.setdefault(
        'log', GroundTruthLog.attach(nodes['lower_body_sim'])))
    found = {topics.TF: [], topics.TF_STATIC: [], topics.ROBOT_DESCRIPTION: []}
    log_times = []  # (log time, header stamp) of /tf [ns]
    for m in read_ros2_messages(str(path), topics=list(found)):
        assert m.schema.name == {topics.ROBOT_DESCRIPTION: 'std_msgs/msg/String'}.get(
            m.channel.topic, 'tf2_msgs/msg/TFMessage')
        found[m.channel.topic].append(m.ros_msg)
        if m.channel.topic == topics.TF:
            log_times.append((m.log_time_ns, _stamp_ns(m.ros_msg.transforms[0].header)))
    return logs['log'], found, log_times


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _matrix(t) -> np.ndarray:
    """The 4×4 homogeneous matrix of a geometry_msgs/Transform."""
    x, y, z, w = t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = t.translation.x, t.translation.y, t.translation.z
    return m


def test_the_recording_holds_the_robot_description(walk):
    _log, found, _ = walk
    assert [m.data for m in found[topics.ROBOT_DESCRIPTION]] == [urdf_text()]


def test_world_to_pelvis_follows_the_ground_truth_pelvis_path(walk):
    """Every step's world → pelvis transform is the sim's pelvis pose at that stamp, and the
    path walks forward."""
    log, found, _ = walk
    base = [t for m in found[topics.TF] for t in m.transforms
            if (t.header.frame_id, t.child_frame_id) == ('world', 'pelvis')]
    dt_ns = round(log.dt_s * 1e9)
    by_step = {}
    for t in base:  # one per step; a lockstep re-send publishes a step again, the same
        k = _stamp_ns(t.header) // dt_ns
        assert by_step.setdefault(k, t.transform) == t.transform, k
    steps = sorted(k for k in by_step if k >= 1)  # the log starts after the first step
    # every step from the first on, up to where the run's end cut the recording short
    # (what was in flight when the master ended the run); past the walk's last landing
    assert steps == list(range(1, steps[-1] + 1)), sorted(set(range(1, steps[-1])) - set(steps))
    assert steps[-1] * log.dt_s > 2.7
    for k in steps:
        tr = by_step[k]
        got = np.array([tr.translation.x, tr.translation.y, tr.translation.z])
        assert np.array_equal(got, log.pelvis[k - 1]), k
        assert np.array_equal([tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w],
                              log.orientation[k - 1]), k
    xs = [by_step[k].translation.x for k in sorted(steps)]
    assert xs[-1] - xs[0] > 0.1  # two steps of 0.1 m


def test_the_feet_hang_from_the_world_as_the_ground_truth_puts_them(walk):
    """At every state-publisher stamp, world → pelvis → ... → each foot composed from the
    recorded /tf and /tf_static puts the foot's frame where the sim's physics has it, within
    0.5 mm (the encoders' quantisation is below that)."""
    log, found, _ = walk
    static = {t.child_frame_id: (t.header.frame_id, _matrix(t.transform))
              for m in found[topics.TF_STATIC] for t in m.transforms}
    assert static  # the hip mounts
    frames: dict[int, dict] = {}
    for m in found[topics.TF]:
        for t in m.transforms:
            frames.setdefault(_stamp_ns(t.header), {})[t.child_frame_id] = (
                t.header.frame_id, _matrix(t.transform))
    dt_ns = round(log.dt_s * 1e9)
    checked = 0
    for stamp, at in frames.items():
        k = stamp // dt_ns
        if not 1 <= k <= len(log.t_s):
            continue
        for side in ('right', 'left'):
            chain = _chain(at, static, f'{side}_foot')
            if chain is None:  # a set the run's end cut short
                continue
            sole = np.array([0.04, 0.0, -0.0468, 1.0])  # the sole's centre, foot frame
            assert np.abs((chain @ sole)[:3] - log.sole_center[side][k - 1]).max() < 5e-4
            checked += 1
    assert checked >= 100  # both feet at 50 Hz over the walk's 3.6 s (more than 300)


def _chain(at: dict, static: dict, frame: str) -> np.ndarray | None:
    """world → ``frame`` composed from one stamp's transforms and the static ones, or None
    if one of the chain's transforms is not in the recording at that stamp."""
    chain = np.eye(4)
    while frame != 'world':
        link = at.get(frame) or static.get(frame)
        if link is None:
            return None
        frame, m = link
        chain = m @ chain
    return chain


def test_the_timeline_is_sim_time(walk):
    """log_time_from_clock: the /tf messages are logged at the recorder's sim time (its
    clock follows /clock), within the walk's few seconds, never at the wall clock's."""
    _log, _, log_times = walk
    logged = [t for t, _stamp in log_times]
    assert max(logged) < 100e9  # a wall clock's would be 1.8e18 ns (2026)
    assert max(logged) > 2.0e9 and max(stamp for _t, stamp in log_times) > 2.0e9
