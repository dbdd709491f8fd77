"""The benchmark's pure parts run and write the documented JSON schema (no timing asserted).

The DDS parts (the distributed stack, real time, scaling) are exercised by ``make bench``
only; here the compute costs and a few hundred steps of the monolithic baseline.
"""
from __future__ import annotations

import json
import math

import pytest
from lower_body_tools.bench.__main__ import SCHEMA, collect, main, tables


def _is_summary(s) -> bool:
    return (set(s) == {'median', 'min', 'max', 'samples'} and len(s['samples']) >= 1
            and s['min'] <= s['median'] <= s['max']
            and all(math.isfinite(x) and x >= 0 for x in s['samples']))


def test_pure_parts_schema():
    res = collect(quick=True, repeat=1, pure_only=True, monolithic_steps=200)
    assert res['schema'] == SCHEMA
    for key in ('uname', 'cpu_model', 'nproc', 'python', 'rclpy', 'git_commit'):
        assert res['conditions'][key]
    for name in ('ppd_law', 'motor_model', 'servo_tick', 'ctc_terms_rnea', 'ctc_terms_mhg',
                 'physics_step'):
        assert _is_summary(res['compute_us'][name]), name
    mono = res['monolithic']['N5-ppd']
    assert mono['steps'] == 200 and _is_summary(mono['steps_per_s'])
    contacts = res['contacts']
    assert contacts['fixed']['contact_points'] == 0
    for base in ('planarized', 'floating'):  # standing on its soles: some points touch
        assert _is_summary(contacts[base]['us_per_step']) and contacts[base]['contact_points']
        assert contacts[base]['ratio_to_fixed'] > 0
    text = tables(res)
    assert 'Compute' in text and 'with and without contacts' in text


def test_main_writes_json_and_markdown(tmp_path, monkeypatch):
    import lower_body_tools.bench.__main__ as bench
    real = bench.collect
    monkeypatch.setattr(bench, 'collect', lambda quick, repeat, pure_only: real(
        quick=True, repeat=1, pure_only=True, monolithic_steps=50))
    assert main(['--out', str(tmp_path), '--quick', '--pure-only']) == 0
    data = json.loads((tmp_path / 'bench.json').read_text())
    assert data['schema'] == SCHEMA and 'compute_us' in data
    assert (tmp_path / 'bench.md').read_text().startswith('# Benchmark')


def test_peer_position_motors_follow_the_paper_motion():
    """pybullet's POSITION_CONTROL peer is a stiff first-order loop on a plant without our
    rotor inertia: it must track to well under a milliradian (a peer that never moved, e.g.
    from reading a stale cached state, shows errors of the whole motion, ~1 rad)."""
    from lower_body_tools.bench.peer import run_peer

    res = run_peer(duration_s=1.0)
    assert max(res['rms_error_rad'].values()) < 1e-3, res['rms_error_rad']


def test_context_switches_count_this_process_sleeping():
    """Each sleep is one voluntary context switch of the sleeping thread."""
    import os
    import time

    from lower_body_tools.bench.procstat import context_switches

    before = sum(context_switches(os.getpid()).values())
    for _ in range(20):
        time.sleep(0.001)
    assert sum(context_switches(os.getpid()).values()) - before >= 20


def test_concurrent_comparison_refuses_a_folder_that_is_no_checkout(tmp_path, capsys):
    from lower_body_tools.bench.concurrent import main
    with pytest.raises(SystemExit) as exit_:
        main([str(tmp_path)])
    assert exit_.value.code == 2 and 'is not a checkout' in capsys.readouterr().err


def test_the_cpu_ceiling_is_the_cores_over_the_cpu_spent_per_step():
    """Sim 50 %, master 10 %, five slaves 10 % each, at 1000 steps/s: 1.1 core-ms per step,
    so two cores kept busy could make 2 / 1.1 ms = 1818 steps/s and no more."""
    from lower_body_tools.bench.__main__ import cpu_ceiling_steps_per_s, cpu_us_per_step

    cpu = {'sim': 50.0, 'master': 10.0, **{f'slave{i}': 10.0 for i in range(5)}}
    us = cpu_us_per_step(cpu, 1000.0)
    assert us == pytest.approx(1100.0)
    assert cpu_ceiling_steps_per_s(us, 2) == pytest.approx(2e6 / 1100.0)
    assert cpu_us_per_step(cpu, 2000.0) == pytest.approx(550.0)  # same CPU, twice the steps
    assert math.isnan(cpu_us_per_step(cpu, 0.0))   # a stack that made no step: no figure
    assert math.isnan(cpu_ceiling_steps_per_s(math.nan, 2))


def test_the_stack_configurations_take_turns_so_a_slow_minute_hits_each_alike(monkeypatch):
    """bench_stack runs every configuration once per repeat, in turn (not each three times
    in a row), and summarises each from its own runs."""
    import lower_body_tools.bench.distributed as distributed
    from lower_body_tools.bench.__main__ import bench_stack
    order = []

    def fake_run(legs, mode, clock_mode, dt, window_s):
        order.append((legs, mode))
        return distributed.StackRun(legs, mode, clock_mode, dt, window_s, 100,
                                    100.0 * len(order), {}, 0.0,
                                    cpu_percent={'sim': 50.0}, peak_rss_mb={'sim': 1.0})

    monkeypatch.setattr(distributed, 'run_stack', fake_run)
    configs = [('right', 'ppd', 'lockstep', 1e-3), ('both', 'ctc', 'lockstep', 1e-3)]
    out = bench_stack(configs, repeat=3, window_s=1.0)
    assert order == [('right', 'ppd'), ('both', 'ctc')] * 3
    assert out['N5-ppd']['steps_per_s']['samples'] == [100.0, 300.0, 500.0]
    assert out['N10-ctc']['steps_per_s']['samples'] == [200.0, 400.0, 600.0]


def test_the_flood_ab_runs_each_clock_mode_with_and_without_the_foreign_writer(monkeypatch):
    import lower_body_tools.bench.distributed as distributed
    from lower_body_tools.bench.__main__ import bench_flood_ab
    calls = []

    def fake_run(legs, mode, window_s, clock_mode='lockstep', flood_hz=0,
                 flood_joint='right_knee_pitch'):
        calls.append((clock_mode, flood_hz, flood_joint))
        return distributed.StackRun(legs, mode, clock_mode, 1e-3, window_s, 100, 100.0, {},
                                    0.0, cpu_percent={'lower_body_sim': 50.0},
                                    peak_rss_mb={'lower_body_sim': 1.0})

    monkeypatch.setattr(distributed, 'run_stack', fake_run)
    out = bench_flood_ab(repeat=1, window_s=1.0)
    knee = 'right_knee_pitch'
    assert calls == [(clock, hz, joint) for clock in ('lockstep', 'realtime') for hz, joint in
                     ((0, knee), (10000, 'left_knee_pitch'), (10000, knee))]
    assert set(out) == {'lockstep', 'realtime'}
    assert set(out['realtime']) == {'none', 'foreign 10 kHz, unread', 'foreign 10 kHz', 'ratio'}
