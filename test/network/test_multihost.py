"""Multi-host: sim + master + recorder on one host, the five slaves on another.

The two hosts are network namespaces joined by a veth pair (:mod:`.netns`); DDS discovery is
SUBNET multicast over the veth and Fast DDS is restricted to UDPv4, so every message between
master/sim and the slaves crosses the veth. Asserts:

* the paper experiment (compressed to 1 s) in lockstep completes, every node exits 0;
* the veth carried the traffic (rx and tx byte counters of both ends grew by > 1 MB);
* the joint positions and velocities of every recorded step are IDENTICAL (np.array_equal)
  to the single-host, in-process run of the same spec;
* with the veth down the stack cannot start (the sim waits for the slaves' subscriptions and
  never publishes step 0): nothing crosses by any other path.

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

from ..support.stack_runs import run_inprocess_recorded

pytestmark = pytest.mark.dds
DURATION_S = 1.0
MIN_CROSSED_BYTES = 1_000_000


@pytest.fixture(scope='module')
def hosts():
    reason = netns_available()
    if reason:
        pytest.skip(f'network namespaces unavailable: {reason}')
    bed = TwoHosts().open()
    try:
        yield bed
    finally:
        bed.close()
        assert not bed.exists(), 'network namespaces left behind'


@pytest.fixture(scope='module')
def runs(hosts, tmp_path_factory):
    """The single-host run (in this process, on this host's loopback) goes in a thread while
    the multi-host one runs in the namespaces: two separate networks, each run lockstep
    (bit-identical whatever the load), so neither waits for the other."""
    tmp = tmp_path_factory.mktemp('multihost')
    use_stack_dds_profile()  # what the in-process run sets, before either starts, as before
    out: dict = {}

    def single_host() -> None:
        try:
            out['single'] = run_inprocess_recorded(tmp, 'single', duration_s=DURATION_S)
        except BaseException as err:  # raised below
            out['error'] = err

    thread = threading.Thread(target=single_host, name='single-host')
    thread.start()
    path = tmp / 'multihost.mcap'
    try:
        multi = run_stack(hosts, StackSpec(record=str(path), duration_s=DURATION_S),
                          tmp / 'multihost', timeout_s=300)
    finally:
        thread.join()
    if 'error' in out:
        raise out['error']
    single = out['single']
    print(f'multi-host run: {multi.wall_s:.1f} s wall, veth a rx/tx '
          f'{multi.crossed_bytes("a")}, b rx/tx {multi.crossed_bytes("b")}')
    return single, multi, read_recording(path), read_joint_states(path)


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


def test_with_the_veth_down_nothing_crosses(hosts, runs, tmp_path):
    """Control: the only path between the hosts is the veth (no shared memory, no lo)."""
    path = tmp_path / 'down.mcap'
    hosts.set_link(False)
    try:
        run = run_stack(hosts, StackSpec(record=str(path), duration_s=DURATION_S),
                        tmp_path / 'down', timeout_s=10)  # well past discovery across the link
    finally:
        hosts.set_link(True)
    assert run.timed_out and not run.master_finished
    assert len(read_joint_states(path)[0]) == 0, 'the sim started without the slaves'
    assert all(code in (0, None) or code < 0 or code == 130 for code in run.codes.values()), \
        run.codes
