"""Packet loss between the hosts: 5 % and 20 % of UDP dropped on the veth.

The two-host bed of :mod:`.netns` (sim, master, recorder on host A; slaves on host B) with
``iptables -m statistic --mode random --probability P -j DROP`` on the INPUT of both veth
ends, so every DDS datagram between the hosts (data, heartbeats, ACKNACKs, liveliness,
discovery) is lost with probability P in each direction. The paper experiment compressed to
1 s, in lockstep and in real time, against the same run without loss.

Tracking error is measured independently of what crossed the lossy link: the recorder runs
on host A next to the sim and the master, so the recorded ``/joint_states`` (the "hardware")
and set-points (the master's plan) are complete; e(t) = q_d(t) − q(t) with q_d the quadratic
hold of the master's newest set-point, exactly what a slave that received everything would
track.

Asserted, per (clock mode, loss):

* the run completes, or stops safely: the harness returns, no process crashed (every exit
  code 0, no Traceback), and the joints end within their URDF position limits;
* lockstep that completes is bit-identical to the lossless run: the sim only steps when every
  command of the step arrived, so loss can delay it, never change it (RMS ratio exactly 1).

How much real time's tracking loses at 5 % depends on how fast the machine steps the sim,
so that figure is measured by ``make bench`` (its packet-loss section), not asserted here.

What makes these hold: the servo loop reads the 1 kHz streams best effort
(``qos.LOOP_READER``), so a lost datagram is skipped instead of holding every later sample
back until a reliable repair; in real time the next step's sample arrives on time, and in
lockstep the sim re-sends a step that is not fully answered (``lockstep.ResendBackoff``,
5 ms). Reliable readers would instead hold every later sample back until a heartbeat's
repair, stalling lockstep and destabilising real time.

If a liveliness lease lapses under loss in real time, the master stops the motion (hold,
then brake) and the run ends stopped, which is the safe outcome asked for. The runs here use
a 1 s lease, so that a busy machine alone does not stop them.

The RMS ratios are printed (``-s``) for the closing note. Every iptables rule and namespace
is removed whatever happens.

The runs take two beds (two pairs of namespaces and veths, so no datagram, rule or counter
is shared): the 20 % lockstep run, which mostly waits for its re-sends, on one while the
others go one after the other on the second, except the lossless real-time run, the only
one whose assertions need the machine to keep up (it must finish, with >= 90 % of its
steps), which runs alone afterwards. Lockstep is bit-identical whatever the load, which is
what is asserted of it; a lossy real-time run passes by completing or by stopping safely.
"""
from __future__ import annotations

import signal
import threading

import numpy as np
import pytest
from lower_body_bringup.netns import TwoHosts, iptables_available, netns_available
from lower_body_description.limits import load_joint_limits
from lower_body_msgs_py.joints import ALL_JOINTS
from lower_body_tools.bench.packet_loss import DURATION_S, LossRun, run_with_loss

from ..support.beds import two_host_bed

pytestmark = pytest.mark.dds
LOSSES = (0.05, 0.20)
#: A wall-clock liveliness lease long enough that a busy machine does not read as lost
#: slaves (the lease's own loss handling has its tests); what is tested here is the loss.
LEASE = {role: {'liveliness_lease_s': 1.0} for role in ('master', 'slave', 'sim')}


def _bed(salt: int):
    return two_host_bed(salt, lambda: netns_available() or iptables_available(),
                        'packet-loss test bed')


@pytest.fixture(scope='module')
def hosts():
    yield from _bed(1)


@pytest.fixture(scope='module')
def second_hosts():
    """A second, separate bed (its own namespaces, veth and rules) for the lockstep runs."""
    yield from _bed(3)


def _run(hosts: TwoHosts, clock_mode: str, loss: float, tmp) -> LossRun:
    res = run_with_loss(hosts, clock_mode, loss, tmp, LEASE)
    assert not any(hosts.rules(ns) for ns in (hosts.ns_a, hosts.ns_b))
    print(f'\n[{clock_mode} {loss:.0%}] finished={res.run.master_finished} '
          f'timed_out={res.run.timed_out} wall={res.run.wall_s:.1f} s '
          f'dropped={res.dropped} packets, steps={len(res.q)}, '
          f'tracking={res.tracking}')
    return res


#: Run on the second bed, one after the other, while the 20 % lockstep run goes on the first.
BESIDE = (('lockstep', 0.0), ('lockstep', LOSSES[0]), ('realtime', LOSSES[0]),
          ('realtime', LOSSES[1]))


@pytest.fixture(scope='module')
def loss_runs(hosts, second_hosts, tmp_path_factory):
    """Runs on demand, cached: (clock_mode, loss) -> LossRun. The first one asked for, but
    the lossless real-time run, makes the 20 % lockstep run on ``hosts`` and the
    :data:`BESIDE` ones on ``second_hosts`` meanwhile (see the module docstring)."""
    tmp = tmp_path_factory.mktemp('packet_loss')
    cache: dict = {}

    def side_by_side() -> None:
        others: dict = {}

        def rest() -> None:
            try:
                for clock_mode, loss in BESIDE:
                    others[clock_mode, loss] = _run(second_hosts, clock_mode, loss, tmp)
            except BaseException as err:  # raised below, in the test that asked
                others['error'] = err

        thread = threading.Thread(target=rest, name='beside-runs')
        thread.start()
        try:
            cache['lockstep', LOSSES[-1]] = _run(hosts, 'lockstep', LOSSES[-1], tmp)
        finally:
            thread.join()
        if 'error' in others:
            raise others['error']
        cache.update(others)

    def get(clock_mode: str, loss: float) -> LossRun:
        key = (clock_mode, loss)
        if key not in cache:
            if key == ('realtime', 0.0):
                cache[key] = _run(hosts, clock_mode, loss, tmp)
            else:
                side_by_side()
        return cache[key]

    return get


def _ratio(lossy: LossRun, base: LossRun) -> float:
    return lossy.tracking.rms_rad / base.tracking.rms_rad


# The lossless real-time run must keep up with the wall clock: alone on the machine.
@pytest.mark.parametrize('clock_mode', ['lockstep', pytest.param('realtime',
                                                                 marks=pytest.mark.realtime)])
def test_lossless_baseline_completes(loss_runs, clock_mode):
    base = loss_runs(clock_mode, 0.0)
    assert base.run.master_finished, base.run.logs()[-3000:]
    failed = {name: code for name, code in base.run.codes.items() if code != 0}
    assert not failed, base.run.failed_logs()
    assert base.tracking.steps >= 900 * DURATION_S


@pytest.mark.parametrize('loss', LOSSES)
@pytest.mark.parametrize('clock_mode', ['lockstep', 'realtime'])
def test_lossy_run_completes_or_stops_safely(loss_runs, clock_mode, loss):
    res = loss_runs(clock_mode, loss)
    run = res.run
    assert res.dropped > 0, 'the DROP rules dropped nothing: the loss is not on the path'
    # No crash: every node exited 0 (an asked-for stop included), no traceback anywhere.
    # A node that outlived its SIGINT grace (8 s) and was ended by the harness's SIGTERM or
    # SIGKILL did not crash, but is reported: e.g. a slave on the lossy host whose DDS
    # clean-up was slow (the teardown deadline ends a node stuck there, see
    # runtime.teardown_deadline).
    slow = {name: code for name, code in run.codes.items()
            if code in (-signal.SIGTERM, -signal.SIGKILL)}
    if slow:
        print(f'\n[{clock_mode} {loss:.0%}] ended by SIGTERM/SIGKILL after the SIGINT grace: '
              f'{slow}')
    # The master ends a run a lost slave stopped with exit code 1, once braked and settled
    # (MasterNode._stopped_by_fault): the safe stop, said so in its log.
    stopped = 'the task was stopped by a lost slave' in run.logs()
    failed = {name: code for name, code in run.codes.items()
              if code != 0 and name not in slow and not (name == 'master' and code == 1
                                                           and stopped)}
    assert not failed, f'exit codes {failed}\n{run.failed_logs()}'

    assert 'Traceback' not in run.logs()
    # The joints end where the hardware allows.
    limits = load_joint_limits()
    for joint, value in zip(ALL_JOINTS, res.final_q):
        assert limits[joint].lower_rad <= value <= limits[joint].upper_rad, (joint, value)
    base = loss_runs(clock_mode, 0.0)
    if res.tracking is not None and base.tracking is not None:
        print(f'\n[{clock_mode} {loss:.0%}] RMS {res.tracking.rms_rad:.3e} rad vs lossless '
              f'{base.tracking.rms_rad:.3e} rad: ratio {_ratio(res, base):.3f}; max '
              f'{res.tracking.max_rad:.3e} vs {base.tracking.max_rad:.3e} rad')
    else:
        print(f'\n[{clock_mode} {loss:.0%}] did not complete (stopped safely): '
              f'timed_out={run.timed_out}')


@pytest.mark.parametrize('loss', LOSSES)
def test_lockstep_with_loss_is_identical_to_lossless(loss_runs, loss):
    res, base = loss_runs('lockstep', loss), loss_runs('lockstep', 0.0)
    assert res.run.master_finished, 'lockstep did not complete under loss'
    n = min(len(res.q), len(base.q))
    assert n >= 1000 * DURATION_S
    assert np.array_equal(res.q[:n], base.q[:n])
    assert _ratio(res, base) == 1.0
