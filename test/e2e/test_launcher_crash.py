"""A slave that dies under the launcher does not take the stack down.

The right-leg stack runs under ``Launcher.wait`` (as ``lower_body_launch`` runs it, with a
recording), in lockstep and in real time; one slave is SIGKILLed mid-motion. The launcher
reports the dead slave at once and keeps the sim and the master up: the sim brakes the lost
joint and keeps publishing, the master stops the motion, brakes every slave and ends the run
(exit code 1); only then does the launcher stop everything, with a non-zero exit code.
Printed: every joint's excursion after the kill and the time from the kill to the brakes.
"""
from __future__ import annotations

import re
import signal
import time

import numpy as np
import pytest
from lower_body_bringup.launcher import Launcher
from lower_body_bringup.stack import StackSpec
from lower_body_msgs_py import topics
from lower_body_msgs_py.joints import leg_joints
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from .test_faults import Capture, servo_modes

pytestmark = [pytest.mark.dds, pytest.mark.realtime]
VICTIM = 'right_knee_pitch'
LATCHED = 4.0  # ServoMode.LATCHED in the servo state's servo_mode field
#: What the nodes log once the stack is tracking (lockstep starts without waiting for the
#: slaves' liveliness: the barrier waits for them).
READY = {'lockstep': ("task 'paper' started", 'every topic of the loop has its publisher'),
         'realtime': ('every subscriber is here', 'every slave is up', "task 'paper' started",
                      'every topic of the loop has its publisher')}
TASK_START = re.compile(r"task 'paper' started at (\d+\.\d+) s")


class TimedCapture(Capture):
    """Capture, with the wall time each line arrived (the launcher's own lines carry none)."""

    def __init__(self):
        super().__init__()
        self.arrivals: list[tuple[float, str]] = []

    def write(self, text: str) -> None:
        super().write(text)
        if text.strip():
            self.arrivals.append((time.time(), text))

    def arrival(self, pattern: str) -> float | None:
        return next((t for t, line in self.arrivals if pattern in line), None)


def joint_states(path):
    """(wall receive time [s], sim stamp [s], q, v) of every /joint_states of a recording."""
    wall, stamp, q, v = [], [], [], []
    with open(path, 'rb') as f:
        for _s, _c, message in make_reader(f).iter_messages(topics=[topics.JOINT_STATES]):
            msg = deserialize_message(message.data, JointState)
            wall.append(message.log_time * 1e-9)
            stamp.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            q.append(list(msg.position))
            v.append(list(msg.velocity))
            names = list(msg.name)
    return np.array(wall), np.array(stamp), np.array(q), np.array(v), names


class ClockWatch:
    """The sim's /clock, heard by a node made before the stack starts (so discovery is done
    when the time matters: the kill then comes at the same sim time, run after run)."""

    def __init__(self):
        import rclpy
        import rclpy.executors
        from lower_body_runtime import qos
        from rosgraph_msgs.msg import Clock

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('crash_clock_watch', context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_s = -1.0
        self.node.create_subscription(Clock, topics.CLOCK, self._on_clock, qos.CLOCK)

    def _on_clock(self, msg) -> None:
        self.sim_s = max(self.sim_s, msg.clock.sec + msg.clock.nanosec * 1e-9)

    def wait_for(self, t_s: float, timeout_s: float) -> float:
        """Spin until the sim time reaches ``t_s`` [s]; the last sim time heard."""
        end = time.monotonic() + timeout_s
        while self.sim_s < t_s and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)
        return self.sim_s

    def close(self) -> None:
        self.node.destroy_node()
        self.context.try_shutdown()


def kill_a_slave_under_wait(tmp_path, clock_mode: str):
    """Start, wait until tracking, SIGKILL the victim's slave, run Launcher.wait; returns
    (exit code, kill wall time, log, recording path, wall time wait returned)."""
    for attempt in (1, 2, 3):
        path = tmp_path / f'{clock_mode}_{attempt}.mcap'
        log = TimedCapture()
        # The safe stop takes sim time (hold, brake, settle): in lockstep on a loaded machine
        # that can be many seconds of wall time, so the launcher's wait after the death is
        # given a minute; what is checked is that the master ends the run, not how fast.
        launcher = Launcher(StackSpec(clock_mode=clock_mode, record=str(path)), log=log,
                            crash_wait_s=60.0)
        clock = ClockWatch()
        launcher.start()
        try:
            for ready in READY[clock_mode]:
                assert log.wait_for(ready, 60), (ready, '\n'.join(log.lines[-30:]))
            # 1 s into the task (5 s of sim time), as test_faults kills its slave
            started = float(TASK_START.search(log.first("task 'paper' started")[1]).group(1))
            sim_s = clock.wait_for(started + 1.0, 60)
            assert sim_s >= started + 1.0, (f'sim time {sim_s} s after 60 s',
                                            '\n'.join(log.lines[-30:]))
            if any(' lost' in line for line in log.lines):
                print(f'\n{clock_mode}: a lease lapsed before the kill (attempt {attempt})')
                continue
            victim = next(c for c in launcher.children if c.spec.name == f'{VICTIM}_slave')
            t_kill = time.time()
            victim.process.send_signal(signal.SIGKILL)
            code = launcher.wait(timeout_s=120)
            return code, t_kill, log, path, time.time()
        finally:
            clock.close()
            if any(c.process.poll() is None for c in launcher.children):
                launcher.stop()
            (tmp_path / f'{clock_mode}_{attempt}.log').write_text(''.join(log.lines))
    raise AssertionError(f'{clock_mode}: no healthy start in three attempts')


@pytest.mark.parametrize('clock_mode', ['lockstep', 'realtime'])
def test_a_killed_slave_leaves_the_stack_up_until_the_safe_stop(tmp_path, clock_mode):
    code, t_kill, log, path, t_end = kill_a_slave_under_wait(tmp_path, clock_mode)
    story = '\n'.join(log.lines[-60:])
    assert code != 0, story
    # Reported at once, by name and signal.
    died = log.arrival(f'launcher: {VICTIM}_slave died, killed by SIGKILL')
    assert died is not None and died - t_kill < 1.0, story
    # The safety chain acted: the sim braked the joint, the master stopped the motion,
    # braked every slave and ended the run.
    sim_brake = log.first(f'sim: slave of {VICTIM} lost', t_kill)
    master_lost = log.first(f'master: slave {VICTIM} lost', t_kill)
    braked = log.first('master: slaves deactivated: damped brakes', t_kill)
    ended = log.first('the task was stopped by a lost slave', t_kill)
    assert sim_brake and master_lost and braked and ended, story
    assert 'launcher: the master did not end the run' not in story, story
    # The sim kept publishing after the kill until the master's safe stop (and after it).
    wall, stamp, q, v, names = joint_states(path)
    k_kill = int(np.searchsorted(wall, t_kill))
    assert k_kill < len(wall), 'no /joint_states after the kill'
    assert wall[-1] >= braked[0], (f'last /joint_states at {wall[-1] - t_kill:.3f} s, brakes '
                                   f'at {braked[0] - t_kill:.3f} s after the kill')
    moving = np.abs(v[k_kill - 1, :5]).max()
    assert stamp[k_kill - 1] < 5.0 and moving > 0.05, (stamp[k_kill - 1], moving)
    # Every joint stays put after the kill.
    excursion_deg = np.degrees(np.max(np.abs(q[k_kill:] - q[k_kill - 1]), axis=0))
    legs = [names.index(j) for j in leg_joints('right')]
    # The brakes as the recording shows them: the other slaves' servo states latched.
    latched = []
    for joint in leg_joints('right'):
        if joint == VICTIM:
            continue
        modes = servo_modes(str(path), joint)
        after = modes[(modes[:, 0] >= t_kill) & (modes[:, 1] == LATCHED)]
        latched.append(after[0, 0] - t_kill if len(after) else np.nan)
    started = float(TASK_START.search(log.first("task 'paper' started")[1]).group(1))
    print(f'\n{clock_mode}: killed at sim time {stamp[k_kill - 1]:.3f} s (task started at '
          f'{started:.3f} s); launcher reported it '
          f'after {(died - t_kill) * 1e3:.0f} ms; sim braked {VICTIM} after '
          f'{sim_brake[0] - t_kill:.3f} s, master detected {master_lost[0] - t_kill:.3f} s, '
          f'slaves deactivated (braked) {braked[0] - t_kill:.3f} s, servo states latched '
          f'{np.nanmin(latched):.3f}-{np.nanmax(latched):.3f} s, master ended the run '
          f'{ended[0] - t_kill:.3f} s, launcher returned {t_end - t_kill:.3f} s after the '
          f'kill (exit code {code}); /joint_states went on for {wall[-1] - t_kill:.3f} s '
          f'({len(wall) - k_kill} messages); excursion after the kill [deg]: ' +
          ', '.join(f'{names[i]} {excursion_deg[i]:.3f}' for i in legs))
    assert np.all(excursion_deg[legs] < 3.0), story
    assert not np.isnan(latched).any(), (latched, story)


def test_keep_running_with_respawn_restarts_the_slave_and_enable_resumes(tmp_path):
    """``--keep-running --respawn`` in real time: the dead slave is restarted with its command
    line, the sim and the master see it back, ``/enable`` resumes; the launcher waits (past
    its crash wait) until it is told to stop, and then reports the failure (exit code 1).
    (In lockstep the launcher does not restart a slave: the barrier would stall.)"""
    import threading

    import rclpy
    import rclpy.executors
    from std_srvs.srv import Trigger

    log = TimedCapture()
    spec = StackSpec(clock_mode='realtime', exit_when_done=False, duration_s=30.0)
    launcher = Launcher(spec, log=log, respawn=True, crash_wait_s=2.0)
    launcher.start()
    result: list[int] = []
    waiter = threading.Thread(target=lambda: result.append(launcher.wait(timeout_s=120)))
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('respawn_test', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        assert log.wait_for('every slave is up', 60), '\n'.join(log.lines[-30:])
        waiter.start()
        time.sleep(1.0)
        victim = next(c for c in launcher.children if c.spec.name == f'{VICTIM}_slave')
        old_pid = victim.process.pid
        t_kill = time.time()
        victim.process.send_signal(signal.SIGKILL)
        assert log.wait_for(f'sim: slave of {VICTIM} is back', 60), '\n'.join(log.lines[-30:])
        assert log.wait_for(f'master: slave {VICTIM} is back', 30), '\n'.join(log.lines[-30:])
        restarted = log.arrival(f'launcher: restarted {VICTIM}_slave')
        assert restarted is not None and restarted - t_kill < 1.0
        new = next(c for c in launcher.children if c.spec.name == f'{VICTIM}_slave')
        assert new.process.pid != old_pid and new.process.poll() is None
        client = node.create_client(Trigger, topics.MASTER_ENABLE)
        assert client.wait_for_service(timeout_sec=10)
        end = time.monotonic() + 30
        while True:
            future = client.call_async(Trigger.Request())
            executor.spin_until_future_complete(future, timeout_sec=2)
            if future.result() is not None and future.result().success:
                break
            assert time.monotonic() < end, (future.result(), '\n'.join(log.lines[-30:]))
            time.sleep(0.2)
        assert log.wait_for('master: slaves activated', 10, after=t_kill)
        time.sleep(2.5)  # past crash_wait_s: kept running all the same
        assert waiter.is_alive() and all(c.process.poll() is None for c in launcher.children)
        print(f'\nrespawn: restarted after {(restarted - t_kill) * 1e3:.0f} ms; enabled again')
    finally:
        node.destroy_node()
        context.try_shutdown()
        launcher._stopping = True  # what Ctrl-C does
        if waiter.is_alive():
            waiter.join(timeout=60)
        if any(c.process.poll() is None for c in launcher.children):
            launcher.stop()
        (tmp_path / 'respawn.log').write_text(''.join(log.lines))
    assert result == [1]
    assert log.arrival(f'launcher: {VICTIM}_slave failed (exit code -9)') is not None
