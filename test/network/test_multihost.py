"""Multi-host: sim + master + recorder on one host, the five slaves on another.

The two hosts are network namespaces joined by a veth pair (:mod:`.netns`); DDS discovery is
SUBNET multicast over the veth and Fast DDS is restricted to UDPv4, so every message between
master/sim and the slaves crosses the veth. Asserts:

* the paper experiment (compressed to 1 s) in lockstep completes, every node exits 0;
* the veth carried the traffic (rx and tx byte counters of both ends grew by > 1 MB);
* the joint positions and velocities of every recorded step are IDENTICAL (np.array_equal)
  to the single-host, in-process run of the same spec;
* with the veth down the stack cannot start (the sim waits for the slaves' subscriptions and
  never publishes step 0): nothing crosses by any other path. This control runs on a second
  bed, made the same way, while the two runs above go on the first.

Namespaces, veths and processes are removed whatever happens (fixture finalizers).
"""
from __future__ import annotations

import threading

import numpy as np
import pytest
from lower_body_bringup.netns import TwoHosts, netns_available, run_stack
from lower_body_bringup.report import read_joint_states, read_recording
from lower_body_bringup.stack import StackSpec
from lower_body_runtime.dds_profile import use_stack_dds_profile

from ..support.beds import two_host_bed
from ..support.stack_runs import run_inprocess_recorded

pytestmark = pytest.mark.dds
DURATION_S = 1.0
MIN_CROSSED_BYTES = 1_000_000


def _bed(salt: int):
    return two_host_bed(salt, netns_available, 'network namespaces')


@pytest.fixture(scope='module')
def hosts():
    yield from _bed(0)


@pytest.fixture(scope='module')
def down_hosts():
    """A second bed, made as the first (its own namespaces and veth), for the control."""
    yield from _bed(2)


def _veth_down_run(hosts: TwoHosts, folder):
    """The stack on ``hosts`` with both veth ends down, for 10 s (well past discovery across
    the link); (run, joint states the recorder got)."""
    path = folder / 'down.mcap'
    hosts.set_link(False)
    try:
        run = run_stack(hosts, StackSpec(record=str(path), duration_s=DURATION_S),
                        folder / 'down', timeout_s=10)
    finally:
        hosts.set_link(True)
    return run, read_joint_states(path)


@pytest.fixture(scope='module')
def all_runs(hosts, down_hosts, tmp_path_factory):
    """The single-host and the multi-host run, one after the other, while the veth-down
    control runs on the second bed: it mostly waits (its nodes never discover each other),
    and its bed shares nothing with the first (other namespaces, veth and /30; UDPv4 only,
    so no shared memory), nor with this host's loopback, where the in-process run goes."""
    tmp = tmp_path_factory.mktemp('multihost')
    # What the in-process run sets in os.environ, set before the control's nodes copy it (as
    # when the control came after it), not while they do.
    use_stack_dds_profile()
    down: dict = {}

    def control() -> None:
        try:
            down['run'] = _veth_down_run(down_hosts, tmp)
        except BaseException as err:  # raised below
            down['error'] = err

    thread = threading.Thread(target=control, name='veth-down')
    thread.start()
    try:
        single = run_inprocess_recorded(tmp, 'single', duration_s=DURATION_S)
        path = tmp / 'multihost.mcap'
        multi = run_stack(hosts, StackSpec(record=str(path), duration_s=DURATION_S),
                          tmp / 'multihost', timeout_s=300)
    finally:
        thread.join()
    if 'error' in down:
        raise down['error']
    print(f'multi-host run: {multi.wall_s:.1f} s wall, veth a rx/tx '
          f'{multi.crossed_bytes("a")}, b rx/tx {multi.crossed_bytes("b")}')
    return {'runs': (single, multi, read_recording(path), read_joint_states(path)),
            'down': down['run']}


@pytest.fixture(scope='module')
def runs(all_runs):
    return all_runs['runs']


def test_multihost_run_completes_and_every_node_exits_cleanly(runs):
    _single, multi, _rec, (t, _q, _v, _names) = runs
    assert multi.master_finished, multi.logs()[-4000:]
    assert all(code == 0 for code in multi.codes.values()), \
        f'{multi.codes}\n{multi.failed_logs()}'
    stuck = [n.spec.name for n in multi.nodes if 'the DDS teardown did not end' in n.output()]
    if stuck:  # Fast DDS stuck deleting the participant: ended by runtime.teardown_deadline
        print(f'\nended by their teardown deadline: {stuck}')
    assert 'Traceback' not in multi.logs()
    assert t[-1] >= DURATION_S


def test_traffic_really_crosses_the_veth(runs):
    _single, multi, _rec, _states = runs
    for host in 'ab':
        rx, tx = multi.crossed_bytes(host)
        assert rx > MIN_CROSSED_BYTES and tx > MIN_CROSSED_BYTES, (host, rx, tx)


def test_multihost_lockstep_is_identical_to_the_single_host_run(runs):
    (_rec_1, (t1, q1, v1, names1)), _multi, rec_m, (tm, qm, vm, names_m) = runs
    assert names1 == names_m
    n = min(len(t1), len(tm))
    assert n >= DURATION_S * 1000, n
    print(f'compared {n} steps ({len(t1)} single-host, {len(tm)} multi-host)')
    assert np.array_equal(t1[:n], tm[:n])
    assert np.array_equal(q1[:n], qm[:n]), float(np.max(np.abs(q1[:n] - qm[:n])))
    assert np.array_equal(v1[:n], vm[:n])
    # The slaves' own reports (commands, errors) crossed the veth and agree too, step by
    # step (by stamp: a slave publishes its state only once the recorder has matched it,
    # so the two recordings may start at different steps).
    for joint, series in _rec_1.joints.items():
        other = rec_m.joints[joint]
        common, i, j = np.intersect1d(series.t_s, other.t_s, return_indices=True)
        assert len(common) >= 0.5 * min(len(series.t_s), len(other.t_s)), joint
        assert np.array_equal(np.asarray(series.effort_nm)[i], np.asarray(other.effort_nm)[j]), \
            joint


def test_with_the_veth_down_nothing_crosses(all_runs):
    """Control: the only path between the hosts is the veth (no shared memory, no lo)."""
    run, (t, _q, _v, _names) = all_runs['down']
    assert run.timed_out and not run.master_finished
    assert len(t) == 0, 'the sim started without the slaves'
    assert all(code in (0, None) or code < 0 or code == 130 for code in run.codes.values()), \
        run.codes
