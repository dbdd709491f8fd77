"""Faults through the real processes (real-time clock, 50 ms liveliness lease).

1. A slave is SIGKILLed mid-trajectory: how long until the master detects it, until the sim
   brakes that joint, and how far every joint moves afterwards.
2. The master is frozen (SIGSTOP): the slaves hold, then latch their brakes; after SIGCONT
   the master's ``enable`` service brings them back.
3. The sim is killed: the slaves stop commanding and report it.

The figures are printed (pytest -s) for the closing note; the asserted bounds leave room for
a loaded 2-core CI machine.
"""
from __future__ import annotations

import os
import re
import signal
import time

import numpy as np
import pytest
import rclpy
import rclpy.executors
from lower_body_bringup.launcher import Launcher
from lower_body_bringup.stack import StackSpec
from lower_body_msgs_py import topics
from lower_body_msgs_py.values import SERVO_STATE_FIELDS
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

pytestmark = [pytest.mark.dds, pytest.mark.realtime]
LOG_TIME = re.compile(r'\[(ERROR|WARN|INFO)\] \[(\d+\.\d+)\]')


class Capture:
    """A file-like sink for the launcher's prefixed log lines, with arrival times."""

    def __init__(self):
        self.lines: list[str] = []

    def write(self, text: str) -> None:
        if text.strip():
            self.lines.append(text)

    def flush(self) -> None:
        pass

    def first(self, pattern: str, after: float = 0.0) -> tuple[float, str] | None:
        """The ROS log time and text of the first line containing ``pattern`` logged after
        the wall time ``after`` (a loaded machine may flap a lease before the fault)."""
        for line in self.lines:
            m = LOG_TIME.search(line)
            if pattern in line and m and float(m.group(2)) > after:
                return float(m.group(2)), line
        return None

    def wait_for(self, pattern: str, timeout_s: float, after: float = 0.0) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.first(pattern, after):
                return True
            time.sleep(0.02)
        return False


def start(tmp_path, name: str, healthy: bool = True,
          **extra) -> tuple[Launcher, Capture, str]:
    """The stack, ready and tracking for 1 s (mid-trajectory), with no supervision event
    yet (with ``healthy=False``, whatever happened in that second: for a fault whose
    outcome an earlier lapse does not change). On this 2-core machine under a full test
    run a 50 ms lease can lapse on its own (the supervisors then stop the motion, by
    design); a fault injected after that would
    not start from a healthy stack, so the start is tried again (three in all), and said so;
    so is a start where a slave's liveliness never reaches the master
    (:data:`LIVELINESS_NEVER_SEEN`) or a slave never commands (the sim names it: its
    /joint_states never arrived)."""
    for attempt in (1, 2, 3):
        started = _start_once(tmp_path, name if attempt == 1 else f'{name}_{attempt}', **extra)
        if started is None:
            lapses = [f'a slave\'s liveliness never reached the master ({LIVELINESS_NEVER_SEEN})']
            print(f'\n{name}: {lapses[0]} (attempt {attempt})')
            continue
        launcher, log, path = started
        time.sleep(1.0)  # mid-trajectory
        lapses = [line.strip() for line in log.lines
                  if ' lost' in line or 'no effort command yet' in line]
        if not lapses or not healthy:
            return launcher, log, path
        launcher.stop()
        (tmp_path / f'launcher_{attempt}.log').write_text(''.join(log.lines))
        print(f'\n{name}: not a healthy start (attempt {attempt}): {lapses[0]}')
    raise AssertionError(f'{name}: no healthy start in three attempts:\n' +
                         '\n'.join(lapses[:10]))


#: The master's reason when its heartbeat reader is matched with the slave's writer and
#: still sees no liveliness. Fast DDS tracks MANUAL_BY_TOPIC liveliness per participant: a
#: reader that matches a writer its participant already holds alive never gets "alive"
#: (its alive_count stays one below the truth: -1 at a lapse, 0 when back), and a fresh
#: reader in the same participant does not either; the master then waits, safely, forever.
LIVELINESS_NEVER_SEEN = 'liveliness not seen yet (heartbeat writers: 1 matched'


def _start_once(tmp_path, name: str, **extra) -> tuple[Launcher, Capture, str] | None:
    """The stack up, or None (stopped) if a slave's liveliness never reached the master
    for 15 s although its writer is matched (:data:`LIVELINESS_NEVER_SEEN`)."""
    path = str(tmp_path / f'{name}.mcap')
    spec = StackSpec(clock_mode='realtime', record=path, exit_when_done=False, extra=extra)
    log = Capture()
    launcher = Launcher(spec, log=log)
    launcher.start()
    # A fault injected before the graph is complete would test discovery, not supervision:
    # wait for the master to have started the task with every slave up, and for the recorder
    # to hear every topic of the loop.
    for ready in ('every subscriber is here', 'every slave is up',
                  'every topic of the loop has its publisher'):
        if ready == 'every slave is up' and not log.wait_for(ready, 15) and any(
                LIVELINESS_NEVER_SEEN in line for line in log.lines):
            launcher.stop()
            (tmp_path / f'{name}_launcher.log').write_text(''.join(log.lines))
            return None
        if not log.wait_for(ready, 60):
            launcher.stop()  # a stack left running would feed every later test of the session
            (tmp_path / 'launcher.log').write_text(''.join(log.lines))
            raise AssertionError(f'{ready!r} not logged within 60 s:\n' +
                                 '\n'.join(log.lines[-30:]))
    return launcher, log, path


def child(launcher: Launcher, name: str):
    return next(c for c in launcher.children if c.spec.name == name)


def joint_states_with_wall_time(path: str):
    """(wall receive time [s], q) of every /joint_states message of a recording."""
    rows = []
    with open(path, 'rb') as f:
        for _s, _c, message in make_reader(f).iter_messages(topics=[topics.JOINT_STATES]):
            msg = deserialize_message(message.data, JointState)
            rows.append((message.log_time * 1e-9, list(msg.position)))
    return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])


def setpoint_arrivals(path: str, joint: str) -> list[tuple[float, float]]:
    """(wall receive time [s], sim-time stamp [s]) of a joint's set-points the recorder
    received, in the order it received them."""
    from trajectory_msgs.msg import JointTrajectory

    out = []
    with open(path, 'rb') as f:
        for _s, _c, message in make_reader(f).iter_messages(topics=[topics.setpoint(joint)]):
            msg = deserialize_message(message.data, JointTrajectory)
            out.append((message.log_time * 1e-9,
                        msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))
    return sorted(out)


def last_setpoint_before_freeze(path: str, joint: str, t_cont: float,
                                hold_timeout_s: float = 0.1) -> float:
    """The stamp [s] of the last set-point a frozen master got out before the freeze.

    The recorder's copies received before SIGCONT (``t_cont``), then its reliable reader's
    repairs of copies it lost, which arrive just after SIGCONT and first, in order. A
    master that resumes then sends a few stale set-points it computes from states queued
    during the freeze: the repairs end at the first
    stamp a hold timeout or more past the one before it (a stream with such a gap would
    have made the slave hold there anyway)."""
    arrivals = setpoint_arrivals(path, joint)
    last = max(stamp for wall, stamp in arrivals if wall < t_cont)
    for _wall, stamp in (a for a in arrivals if a[0] >= t_cont):
        if stamp <= last:
            continue
        if stamp - last >= hold_timeout_s:
            break
        last = stamp
    return last


def servo_modes(path: str, joint: str):
    """(wall receive time [s], servo_mode, sim time [s]) of a slave's state reports."""
    k = SERVO_STATE_FIELDS.index('servo_mode')
    rows = []
    with open(path, 'rb') as f:
        for _s, _c, message in make_reader(f).iter_messages(topics=[topics.state(joint)]):
            msg = deserialize_message(message.data, Float64MultiArray)
            rows.append((message.log_time * 1e-9, msg.data[k], msg.data[0]))
    return np.array(rows)


def native_stack(pid: int) -> str:
    """py-spy's native stack dump of a process ('' if py-spy cannot say)."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    spy = shutil.which('py-spy') or str(Path(sys.executable).with_name('py-spy'))
    try:
        return subprocess.run([spy, 'dump', '--native', '--pid', str(pid)],
                              capture_output=True, text=True, timeout=20).stdout
    except (OSError, subprocess.SubprocessError):
        return ''


def native_stacks(launcher: Launcher, names) -> dict[str, str]:
    """The native stacks of these children, by name."""
    return {n: native_stack(child(launcher, n).process.pid) for n in sorted(names)}


def printable(stacks: dict[str, str]) -> str:
    return '\n'.join(f'--- {n}\n{stack}' for n, stack in stacks.items())


def kill_slave_once(tmp_path, name: str):
    """Kill a slave mid-trajectory; (master detection s, sim brake s, excursion per joint
    in the next 1 s [deg], the story for a failure, the stacks of the late writers)."""
    launcher, log, path = start(tmp_path, name)
    late_stacks = {}
    try:
        victim = child(launcher, 'right_knee_pitch_slave')
        t_kill = time.time()
        victim.process.send_signal(signal.SIGKILL)
        # Past the bound with no detection: where are the writers? (py-spy pauses a
        # process for its dump, so only one already late is dumped.)
        late = {'master': not log.wait_for('master: slave right_knee_pitch lost', 0.3,
                                           after=t_kill)}
        late['lower_body_sim'] = not log.wait_for('sim: slave of right_knee_pitch lost',
                                                  max(0.01, t_kill + 0.3 - time.time()),
                                                  after=t_kill)
        late_stacks = native_stacks(launcher, [n for n, is_late in late.items() if is_late])
        assert log.wait_for('master: slave right_knee_pitch lost', 5, after=t_kill)
        assert log.wait_for('sim: slave of right_knee_pitch lost', 5, after=t_kill)
        time.sleep(1.5)
    finally:
        launcher.stop()
    master_s = log.first('master: slave right_knee_pitch lost', t_kill)[0] - t_kill
    sim_s = log.first('sim: slave of right_knee_pitch lost', t_kill)[0] - t_kill
    t, q = joint_states_with_wall_time(path)
    at_fault = q[np.searchsorted(t, t_kill)]
    after = (t >= t_kill) & (t <= t_kill + 1.0)
    excursion_deg = np.degrees(np.max(np.abs(q[after] - at_fault), axis=0))
    gaps = np.diff(t[after]) if after.sum() > 1 else np.array([np.nan])
    story = (f'{after.sum()} joint states in the second after the kill, longest gap '
             f'{np.nanmax(gaps):.3f} s\n' + '\n'.join(log.lines)[-6000:])
    return master_s, sim_s, excursion_deg, story, late_stacks


#: The bound on detecting a dead slave, in wall time: the safety requirement (a few leases),
#: not a figure of this machine's speed (``make bench`` measures that).
DETECTION_BOUND_S = 0.5


def test_killed_slave_is_detected_braked_and_the_leg_stays_put(tmp_path):
    """Detection within 0.5 s (ten 50 ms leases), and no joint moves more than 3° in the
    second after.

    On Fast DDS shared memory (rmw's own choice under LOCALHOST, before the stack's
    localhost UDP profile) this can fail: a reader killed while it holds its port's mutex
    leaves it locked, and the sim and the master block in
    ``SharedMemManager::Port::try_push`` for 1 s at every send to it.
    A late detection says where the late writers are (their native stacks).
    """
    master_s, sim_s, excursion_deg, story, stacks = kill_slave_once(tmp_path, 'kill_slave')
    late = not (0.0 < master_s < DETECTION_BOUND_S and 0.0 < sim_s < DETECTION_BOUND_S)
    print(f'\nkill slave: master detected after {master_s * 1e3:.0f} ms, sim braked after '
          f'{sim_s * 1e3:.0f} ms, max excursion per joint in the next 1 s [deg]: '
          f'{np.round(excursion_deg[:5], 2)}')
    assert not late, story + '\n' + printable(stacks)[-4000:]
    assert np.all(excursion_deg < 3.0), story


class SimClock:
    """The sim's /clock as a node of the test hears it."""

    def __init__(self, node):
        from lower_body_runtime import qos
        from rosgraph_msgs.msg import Clock

        self.sim_s = -1.0
        node.create_subscription(Clock, topics.CLOCK, self._on_clock, qos.CLOCK)

    def _on_clock(self, msg) -> None:
        self.sim_s = max(self.sim_s, msg.clock.sec + msg.clock.nanosec * 1e-9)

    def wait_for(self, executor, t_s: float, timeout_s: float) -> float:
        """Spin until the sim time heard reaches ``t_s`` [s]; the last one heard."""
        end = time.monotonic() + timeout_s
        while self.sim_s < t_s and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        return self.sim_s


#: How long the master stays frozen, in sim time [s]: the slaves' watchdog runs on it, and
#: hold (0.1 s after the last set-point expired) and brake (0.2 s later) must both fall in
#: the 0.4 s checked below, however fast the machine steps the sim.
FROZEN_SIM_S = 1.0


def test_frozen_master_slaves_hold_then_brake_and_resume_after_enable(tmp_path):
    launcher, log, path = start(tmp_path, 'freeze_master')
    master = child(launcher, 'master')
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('fault_test', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    clock = SimClock(node)
    try:
        assert clock.wait_for(executor, 0.0, 30) >= 0.0, 'no /clock heard in 30 s'
        t_stop = time.time()
        master.process.send_signal(signal.SIGSTOP)
        frozen_at = clock.sim_s
        reached = clock.wait_for(executor, frozen_at + FROZEN_SIM_S, 120)
        assert reached >= frozen_at + FROZEN_SIM_S, (
            f'sim time {reached:.3f} s after 120 s frozen at {frozen_at:.3f} s')
        t_cont = time.time()
        master.process.send_signal(signal.SIGCONT)
        client = node.create_client(Trigger, topics.MASTER_ENABLE)
        assert client.wait_for_service(timeout_sec=10)
        # Frozen, the master missed every slave's lease: it reports them back within a
        # lease or two after SIGCONT, and refuses to enable while any is still lost.
        end = time.monotonic() + 20
        while True:
            future = client.call_async(Trigger.Request())
            executor.spin_until_future_complete(future, timeout_sec=2)
            if future.result() is not None and future.result().success:
                break
            assert time.monotonic() < end, (future.result(), '\n'.join(
                line for line in log.lines if 'master' in line or 'QoS' in line)[-5000:])
            time.sleep(0.2)
        time.sleep(2.0)
    finally:
        node.destroy_node()
        context.try_shutdown()
        launcher.stop()
        (tmp_path / 'launcher.log').write_text(''.join(log.lines))
    for joint in ('right_hip_pitch', 'right_knee_pitch'):
        # Everything on the hardware's (sim) clock, which the slave's watchdog runs on: the
        # last set-point the master got out before the freeze expired 5 ms (one task period)
        # after its stamp.
        last = last_setpoint_before_freeze(path, joint, t_cont)
        expired = last + 0.005
        modes = servo_modes(path, joint)
        during = modes[(modes[:, 2] > last) & (modes[:, 2] < last + 0.4)]  # > brake timeout
        held = during[during[:, 1] == 2.0]                         # ServoMode.HOLD
        latched = during[during[:, 1] == 4.0]                      # ServoMode.LATCHED
        seen = (f'last set-point before the freeze {last:.3f} s sim time; '
                f'modes then: {np.unique(during[:, 1], return_counts=True)}; '
                f'{len(modes)} states from {modes[0, 2]:.3f} to {modes[-1, 2]:.3f} s')
        story = '\n'.join(line for line in log.lines if 'master' in line or joint in line)
        assert len(held), (f'{joint} never held: {seen}', story[-6000:])
        assert len(latched), (f'{joint} never braked: {seen}', story[-6000:])
        # A frozen master's lease lapses: a loss (ERROR), not the run's end ("master left").
        assert f'{joint}: master lost (liveliness)' in story, story[-6000:]
        hold_s, brake_s = held[0, 2] - expired, latched[0, 2] - expired
        print(f'\nfreeze master: {joint} held {hold_s * 1e3:.0f} ms and braked '
              f'{brake_s * 1e3:.0f} ms of sim time after its last set-point expired '
              f'({(latched[0, 0] - t_stop) * 1e3:.0f} ms wall after SIGSTOP); final mode after '
              f'enable: {modes[-1, 1]:.0f}')
        # hold_timeout_s and brake_timeout_s after the expiry of the last set-point the slave
        # got (the recorder may have seen one or two more the frozen master had in flight,
        # or fewer: the slave's copies of the last ones lost);
        # the two timeouts measured from the same expiry differ by exactly 0.2 s. The servo
        # sees time only at its ticks (the readings it gets: best effort, so one may be
        # skipped under load): each mode change lies after the tick before the first state
        # showing it and at or before that state, so 0.2 s lies between
        # (tick before brake - first hold) and (first brake - tick before hold).
        # The recorder may have heard set-points the slave never got (the frozen master's
        # last ones, lost with it), so the slave's own expiry can come earlier than the one
        # seen here: the hold comes no later than hold_timeout_s after the newest one seen
        # (the timeout itself, to the tick, is checked on the servo alone).
        stamps = np.unique(modes[:, 2])
        before_hold = stamps[stamps < held[0, 2]][-1]
        assert before_hold - expired <= 0.1 + 0.005 + 0.002 + 1e-9, (
            f'tick before the hold at {before_hold:.3f}; {seen}', story[-6000:])
        before_brake = stamps[stamps < latched[0, 2]][-1]
        assert before_brake - held[0, 2] - 1e-9 < 0.2 <= latched[0, 2] - before_hold + 1e-9, (
            f'hold at {held[0, 2]:.3f} (tick before {before_hold:.3f}), brake at '
            f'{latched[0, 2]:.3f} (tick before {before_brake:.3f}); {seen}', story[-6000:])
        # tracking/holding again after enable
        assert modes[-1, 1] in (1.0, 2.0), (modes[-1], '\n'.join(
            line for line in log.lines if 'master' in line or joint in line)[-6000:])


def kill_sim_once(tmp_path, name: str):
    """Kill the sim; (the launcher, the slaves that reported it within 5 s, every slave,
    the native stacks of those that did not, the log tail)."""
    # A lease that lapsed before the kill stops the motion, not the slaves' sensor watchdog:
    # every slave must still report the sim gone.
    launcher, log, _path = start(tmp_path, name, healthy=False)

    def reporters() -> set[str]:
        return {line.split(']')[0].strip('[ ') for line in log.lines
                if 'no /joint_states for' in line}

    names = {c.spec.name for c in launcher.children if c.spec.name.endswith('_slave')}
    silent_stacks = {}
    try:
        killed = time.monotonic()
        child(launcher, 'lower_body_sim').process.send_signal(signal.SIGKILL)
        assert log.wait_for('no /joint_states for', 5), '\n'.join(log.lines[-20:])
        # Every slave must notice (0.5 s sensor timeout, 50 ms watchdog): all five within
        # 5 s of the kill.
        while len(reporters()) < 5 and time.monotonic() - killed < 5.0:
            time.sleep(0.05)
        print(f'\nkill sim: {len(reporters())} slaves reported it within '
              f'{time.monotonic() - killed:.2f} s')
        silent_stacks = native_stacks(launcher, names - reporters())
        (tmp_path / f'{name}_silent_stacks.txt').write_text(printable(silent_stacks))
    finally:
        launcher.stop()
        (tmp_path / f'{name}_launcher.log').write_text(''.join(log.lines))
    return launcher, reporters(), names, silent_stacks, '\n'.join(log.lines[-30:])


def test_killed_sim_slaves_stop_commanding_and_report_it(tmp_path):
    """Every slave reports the sim gone within 5 s (0.5 s sensor timeout; on shared memory
    a slave's publishes to the dead sim's port could hold it up for seconds). A slave still
    silent says where it is (its native stack)."""
    launcher, reported, names, stacks, tail = kill_sim_once(tmp_path, 'kill_sim')
    silent = names - reported
    assert reported == names, (silent, tail, printable(stacks)[-4000:])
    for c in launcher.children:
        with pytest.raises(ProcessLookupError):
            os.kill(c.process.pid, 0)
