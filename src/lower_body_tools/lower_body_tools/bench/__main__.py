"""``python -m lower_body_tools.bench --out runs/bench [--quick] [--repeat N]``.

Runs, in this order and in one process tree: the compute costs (timeit), the monolithic
baseline, the tracking comparison with pybullet's position motors, the physics step with
and without ground contacts, the distributed stack in lockstep (N = 5, 10; ppd, ctc), in
real time (1 kHz, 500 Hz), the A/B comparisons (the ground walk with contacts against the
fixed base among them), real time with packet loss across two hosts and the synthetic
scaling stack (N = 5, 10, 20). Every timed figure is
repeated; the JSON keeps every sample, the table shows the median and the spread (min-max).
Ratios are taken between figures of the same run.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import sys
import time
from pathlib import Path

from lower_body_msgs_py import topics
from lower_body_tools.bench.conditions import conditions

SCHEMA = 'lower_body_bench/1'


def summary(samples: list[float]) -> dict[str, object]:
    """Median, min, max and the samples."""
    return {'median': statistics.median(samples), 'min': min(samples), 'max': max(samples),
            'samples': list(samples)}


def _log(text: str) -> None:
    print(f'bench: {text}', file=sys.stderr, flush=True)


def bench_compute(number: int, repeat: int) -> dict[str, dict]:
    """µs per call of the pure cores."""
    from lower_body_tools.bench.compute import compute_costs
    return {k: summary(v) for k, v in compute_costs(number, repeat).items()}


def bench_monolithic(steps: int | None, repeat: int, legs_list=('right', 'both'),
                     modes=('ppd', 'ctc')) -> dict[str, dict]:
    """Steps/s of the one-process loop per (N, mode)."""
    from lower_body_tools.bench.monolithic import run_monolithic
    out = {}
    for legs in legs_list:
        for mode in modes:
            runs = [run_monolithic(mode, legs, steps=steps) for _ in range(repeat)]
            n = 5 if legs == 'right' else 10
            out[f'N{n}-{mode}'] = {'steps_per_s': summary([r.steps_per_s for r in runs]),
                                   'steps': runs[0].steps}
    return out


def bench_tracking() -> dict[str, object]:
    """RMS error per joint: pybullet POSITION_CONTROL vs ours (monolithic loop) ppd/ctc."""
    from lower_body_tools.bench.monolithic import run_monolithic
    from lower_body_tools.bench.peer import run_peer
    peer = run_peer()
    ours = {m: run_monolithic(m) for m in ('ppd', 'ctc')}
    return {'runner': 'monolithic loop (same objects as the nodes, no DDS), paper experiment '
                      '5 s, right leg, error = q_d(t) - q_measured(t) at 1 kHz over [0, 5 s]',
            'rms_error_rad': {'pybullet_position_control': peer['rms_error_rad'],
                              'ppd': ours['ppd'].rms_error_rad, 'ctc': ours['ctc'].rms_error_rad},
            'max_error_rad': {'pybullet_position_control': peer['max_error_rad'],
                              'ppd': ours['ppd'].max_error_rad, 'ctc': ours['ctc'].max_error_rad},
            'peer_gains': {k: peer[k] for k in ('position_gain', 'velocity_gain',
                                                'omega_n_rad_s', 'force_limit_nm')}}


def bench_flood_ab(repeat: int, window_s: float) -> dict[str, dict]:
    """The sender checks under a foreign writer flooding the knee's effort commands at
    10 kHz (:mod:`.flood`, a process of its own) vs none, N5-ppd, lockstep and real time.
    The same flood on a joint no slave of the leg drives (nobody reads it) tells the
    flood's own CPU from what dropping its samples costs the sim."""
    variants = {'none': {}, 'foreign 10 kHz, unread': {'flood_hz': 10000,
                                                      'flood_joint': 'left_knee_pitch'},
                'foreign 10 kHz': {'flood_hz': 10000}}
    return {clock: bench_ab(f'flood ({clock})', variants, repeat, window_s, clock_mode=clock)
            for clock in ('lockstep', 'realtime')}


def _stack_summary(runs) -> dict[str, object]:
    lat = {k: summary([r.latency_us[k] for r in runs if r.latency_us])
           for k in ('p50', 'p99', 'max') if any(r.latency_us for r in runs)}
    nodes = runs[0].cpu_percent.keys()
    return {'steps_per_s': summary([r.steps_per_s for r in runs]),
            'cpu_us_per_step': summary([cpu_us_per_step(r.cpu_percent, r.steps_per_s)
                                        for r in runs]),
            'real_time_factor': summary([r.steps_per_s * r.dt_s for r in runs]),
            'deadline_miss_rate': summary([r.deadline_miss_rate for r in runs]),
            'latency_us': lat,
            'window_s': runs[0].window_s,
            'cpu_percent': {n: summary([r.cpu_percent[n] for r in runs]) for n in nodes},
            'peak_rss_mb': {n: max(r.peak_rss_mb[n] for r in runs) for n in nodes},
            'wakes_per_step': {n: summary([r.wakes_per_step[n] for r in runs])
                               for n in nodes if all(n in r.wakes_per_step for r in runs)},
            'errors': sorted({e for r in runs for e in r.errors})}


def cpu_us_per_step(cpu_percent: dict[str, float], steps_per_s: float) -> float:
    """CPU time of all the nodes together per lockstep step [µs]: the sum of their CPU (%
    of one core) over the steps made."""
    return sum(cpu_percent.values()) / 100.0 / steps_per_s * 1e6 if steps_per_s else math.nan


def cpu_ceiling_steps_per_s(us_per_step: float, cores: int) -> float:
    """The steps/s the machine's cores could give at that CPU cost per step if the loop kept
    every core busy (no waiting, no other work): what a faster barrier alone can reach."""
    return cores * 1e6 / us_per_step if us_per_step > 0 else math.nan


def bench_stack(configs, repeat: int, window_s: float) -> dict[str, dict]:
    """The distributed stack for each (legs, mode, clock_mode, dt_s): every configuration in
    turn, ``repeat`` times, so that the host's drifting speed hits each alike (run three
    times in a row, one slow minute would fall on one configuration alone)."""
    from lower_body_tools.bench.distributed import run_stack
    keys = [f'N{5 if legs == "right" else 10}-{mode}' if clock_mode == 'lockstep'
            else f'N{5 if legs == "right" else 10}-{mode}-{round(1 / dt)}Hz'
            for legs, mode, clock_mode, dt in configs]
    runs: dict[str, list] = {key: [] for key in keys}
    for _ in range(repeat):
        for key, (legs, mode, clock_mode, dt) in zip(keys, configs, strict=True):
            _log(f'{clock_mode} {key} ...')
            runs[key].append(run_stack(legs, mode, clock_mode, dt, window_s=window_s))
    return {key: _stack_summary(runs[key]) for key in keys}


def bench_ab(what: str, variants: dict[str, dict], repeat: int, window_s: float,
             mode: str = 'ppd', legs: str = 'right', **common) -> dict[str, dict]:
    """N = 5 (lockstep unless ``common`` says otherwise), one run per variant in turn
    (``run_stack`` keyword arguments), so that drifting machine load hits every variant
    alike; ``ratio`` is the last variant's median steps/s over the first's."""
    from lower_body_tools.bench.distributed import run_stack
    runs: dict[str, list] = {name: [] for name in variants}
    for _ in range(repeat):
        for name, kwargs in variants.items():
            _log(f'{what} A/B: {name} ...')
            runs[name].append(run_stack(legs, mode, window_s=window_s, **common, **kwargs))
    out = {name: _stack_summary(r) for name, r in runs.items()}
    first, last = list(variants)[0], list(variants)[-1]
    out['ratio'] = (out[last]['steps_per_s']['median']
                    / max(out[first]['steps_per_s']['median'], 1e-9))
    return out


def bench_contacts(steps: int, repeat: int) -> dict[str, dict]:
    """µs per physics step on the fixed base (no ground) and standing on the ground, both
    legs driven (:mod:`.contacts`); each ground base's ratio to the fixed base."""
    from lower_body_tools.bench.contacts import contact_costs
    out = {base: {'us_per_step': summary(v['us']), 'contact_points': v['contacts']}
           for base, v in contact_costs(steps, repeat).items()}
    fixed = out['fixed']['us_per_step']['median']
    for base in ('planarized', 'floating'):
        out[base]['ratio_to_fixed'] = out[base]['us_per_step']['median'] / max(fixed, 1e-9)
    return out


def bench_ground_ab(repeat: int, window_s: float, mode: str) -> dict[str, dict]:
    """Lockstep with contacts: the ground walk on the planarizer (W1, ten slaves) and the
    free 3-D walk (W2, the ankle-roll robot's twelve slaves) against the fixed base's paper
    experiment (ten), distributed, alternating runs; the ratio is W1's to the fixed base."""
    return bench_ab(f'ground walk ({mode})', {
        'fixed base, paper task': {},
        'free 3-D, ground walk (W2, N12)': {'task': 'ground_walk', 'base': 'floating',
                                            'robot': 'ankle_roll'},
        'planarized, ground walk': {'task': 'ground_walk', 'base': 'planarized'}},
        repeat, window_s, mode, legs='both')


def bench_executor_ab(repeat: int, window_s: float) -> dict[str, dict]:
    """rclpy's SingleThreadedExecutor vs the LeanExecutor (N5-ppd lockstep)."""
    return bench_ab('executor', {name: {'env': {'LOWER_BODY_EXECUTOR': name}}
                                 for name in ('single', 'lean')}, repeat, window_s)


#: The whole process on its pure-Python path (lower_body_runtime.acceleration).
PYTHON_PATHS = {'LOWER_BODY_ACCELERATION': 'python'}


def bench_native_ab(repeat: int, window_s: float) -> dict[str, dict]:
    """Every process of the stack on its pure-Python path vs its compiled parts (the
    executor's wait over rcl, the receive-thread dispatch, the slaves' nominal tick, the
    sim's effort gate, nominal step and drive-train kernel), N5-ppd lockstep."""
    return bench_ab('C paths', {'python': {'env': PYTHON_PATHS}, 'c': {}}, repeat, window_s)


#: The SCHED_FIFO priority of the scheduling A/B (ros2_control's default for its loop).
FIFO_PRIORITY = 50


def fifo_refused() -> str:
    """Why this process's children cannot get SCHED_FIFO at :data:`FIFO_PRIORITY` ('' if
    they can), asked of the kernel by a child (root without CAP_SYS_NICE, as in a default
    container, is refused too)."""
    import subprocess
    probe = subprocess.run([sys.executable, '-c', 'import os; os.sched_setscheduler(0, '
                            f'os.SCHED_FIFO, os.sched_param({FIFO_PRIORITY}))'],
                           capture_output=True, text=True, timeout=60)
    if probe.returncode == 0:
        return ''
    return (f'SCHED_FIFO {FIFO_PRIORITY} refused here (no CAP_SYS_NICE and RLIMIT_RTPRIO < '
            f'{FIFO_PRIORITY})')


def bench_scheduling_ab(repeat: int, window_s: float) -> dict[str, dict]:
    """Real time at 1 kHz (N5-ppd): the default scheduler, SCHED_FIFO for the 1 kHz loop
    (sim and slaves: ``lower_body_launch --rt-priority``), and for the master too
    (``realtime_priority``, lower_body_runtime.scheduling)."""
    def fifo(roles):
        return {'extra': {role: {'realtime_priority': FIFO_PRIORITY} for role in roles}}
    return bench_ab('real-time scheduling', {
        'default': {}, 'fifo: sim, slaves, master': fifo(('sim', 'slave', 'master')),
        'fifo: sim, slaves': fifo(('sim', 'slave'))},
        repeat, window_s, clock_mode='realtime', dt_s=1e-3)


def bench_lookahead_ab(repeat: int, window_s: float, mode: str) -> dict[str, dict]:
    """The master sending each period's set-points at its own tick (look-ahead 0: the
    slaves wait for them every task tick) vs one period ahead (look-ahead 1)."""
    return bench_ab(f'look-ahead ({mode})',
                    {f'lookahead {k}': {'extra': {'master': {'setpoint_lookahead': k}}}
                     for k in (0, 1)}, repeat, window_s, mode)


def bench_feed_ab(repeat: int, window_s: float) -> dict[str, dict]:
    """The master reading every step of /joint_states vs the sim's task-rate copy
    (``task_state_period_steps``), N5-ppd lockstep."""
    every_step = {'sim': {'task_state_period_steps': 0},
                  'master': {'joint_states_topic': topics.JOINT_STATES}}
    return bench_ab('master state feed', {'every step': {'extra': every_step},
                                          'task rate': {}}, repeat, window_s)


def bench_packet_loss(repeat: int, loss: float = 0.05) -> dict[str, object]:
    """Real time across two hosts (network namespaces) with ``loss`` of the UDP between
    them dropped: RMS tracking error over the lossless run's, pairs run back to back."""
    import tempfile

    from lower_body_bringup.netns import iptables_available, netns_available
    from lower_body_tools.bench.packet_loss import realtime_loss_ratio
    refused = netns_available() or iptables_available()
    if refused:
        return {'refused': refused}
    with tempfile.TemporaryDirectory(prefix='bench_loss_') as folder:
        return realtime_loss_ratio(Path(folder), loss, repeat)


def bench_scaling(ns, repeat: int, window_s: float) -> dict[str, dict]:
    """The synthetic N-joint stack."""
    from lower_body_tools.bench.distributed import run_synthetic
    out = {}
    for n in ns:
        runs = []
        for _ in range(repeat):
            _log(f'synthetic N={n} ...')
            runs.append(run_synthetic(n, window_s=window_s))
        out[f'N{n}'] = _stack_summary(runs)
        med = out[f'N{n}']['steps_per_s']['median']
        out[f'N{n}']['us_per_step'] = 1e6 / med if med else None
    return out


def collect(quick: bool = False, repeat: int | None = None, pure_only: bool = False,
            monolithic_steps: int | None = None) -> dict[str, object]:
    """Every figure of the bench as one JSON-able dict (``pure_only``: no DDS parts)."""
    repeat = repeat or (1 if quick else 3)
    window = 3.0 if quick else 5.0
    t0 = time.monotonic()
    res: dict[str, object] = {'schema': SCHEMA, 'conditions': conditions(),
                              'settings': {'quick': quick, 'repeat': repeat, 'window_s': window,
                                           'pure_only': pure_only}}
    _log('compute costs ...')
    res['compute_us'] = bench_compute(300 if quick else 3000, repeat if quick else 5)
    _log('monolithic baseline ...')
    steps = monolithic_steps or (500 if quick else None)
    res['monolithic'] = bench_monolithic(steps, repeat,
                                         ('right',) if quick else ('right', 'both'),
                                         ('ppd',) if quick else ('ppd', 'ctc'))
    if not quick:
        _log('tracking vs pybullet position motors ...')
        res['tracking'] = bench_tracking()
    _log('physics step with and without contacts ...')
    res['contacts'] = bench_contacts(300 if quick else 3000, repeat)
    if not pure_only:
        lock = ([('right', 'ppd', 'lockstep', 1e-3)] if quick else
                [(legs, mode, 'lockstep', 1e-3) for legs in ('right', 'both')
                 for mode in ('ppd', 'ctc')])
        res['lockstep'] = bench_stack(lock, repeat, window)
        rt = ([('right', 'ppd', 'realtime', 1e-3)] if quick else
              [('right', 'ppd', 'realtime', 1e-3), ('right', 'ppd', 'realtime', 2e-3)])
        res['realtime'] = bench_stack(rt, repeat, window)
        refused = fifo_refused()
        res['scheduling_ab'] = ({'refused': refused} if refused else
                                bench_scheduling_ab(repeat, window))
        res['executor_ab'] = bench_executor_ab(repeat, window)
        res['native_ab'] = bench_native_ab(repeat, window)
        res['lookahead_ab'] = {mode: bench_lookahead_ab(repeat, window, mode)
                               for mode in (('ppd',) if quick else ('ppd', 'ctc'))}
        res['feed_ab'] = bench_feed_ab(repeat, window)
        res['ground_ab'] = {mode: bench_ground_ab(repeat, window, mode)
                            for mode in (('ppd',) if quick else ('ppd', 'ctc'))}
        res['flood_ab'] = bench_flood_ab(repeat, window)
        if not quick:
            _log('real time with packet loss across two hosts ...')
            res['packet_loss'] = bench_packet_loss(repeat)
        res['scaling'] = bench_scaling((5,) if quick else (5, 10, 20), repeat, window)
        res['ratios'] = {k: v['steps_per_s']['median'] / res['monolithic'][k]['steps_per_s']
                         ['median'] for k, v in res['lockstep'].items() if k in res['monolithic']}
    from lower_body_tools.bench.conditions import load_average
    res['conditions']['load_average_at_end'] = load_average()
    res['bench_wall_s'] = time.monotonic() - t0
    return res


# --- output ------------------------------------------------------------------------------

def _ms(s: dict) -> str:
    return f"{s['median']:.4g} [{s['min']:.4g}–{s['max']:.4g}]"


def _cpu_ab_table(ab: dict, title: str, column: str, ratio: str) -> list[str]:
    """An A/B's lines: steps/s, CPU per step of all nodes, latency, the ratio."""
    out = ['', f'### {title}', '',
           f'| {column} | steps/s | CPU per step [ms], all nodes | latency p50 [µs] |',
           '|---|---|---|---|']
    for name, v in ab.items():
        if name.endswith('ratio'):
            continue
        lat = v['latency_us']
        cpu = sum(c['median'] for c in v.get('cpu_percent', {}).values())
        sps = v['steps_per_s']['median']
        out.append(f"| {name} | {_ms(v['steps_per_s'])} | "
                   f"{cpu / sps * 10 if sps else float('nan'):.2f} | "
                   f"{lat['p50']['median']:.0f} |" if lat else f'| {name} | – | – | – |')
    out.append(f"\n{ratio} = {ab['ratio']:.2f}")
    return out


def tables(res: dict) -> str:
    """The Markdown tables of a result."""
    c = res['conditions']
    out = [f"Machine: `{c['uname']}`; CPU {c['cpu_model']} × {c['nproc']}; Python "
           f"{c['python']}, rclpy {c['rclpy']}, {c['rmw']}; commit `{c['git_commit'][:12]}`"
           f"{' (dirty tree)' if c['git_dirty'] else ''}; {c['date_utc']}. Median "
           f"[min–max] of {res['settings']['repeat']} runs; windows of "
           f"{res['settings']['window_s']} s after 1 s warm-up. Load average at start / end: "
           f"{c['load_average_at_start']} / {c.get('load_average_at_end')} (other work on "
           "this machine skews absolute figures; compare ratios within one run).", '']
    if 'lockstep' in res:
        out += ['### Lockstep throughput (distributed: sim + master + N slaves, separate '
                'processes via the launcher, no recorder)', '',
                '| config | steps/s | RTF @1 kHz | monolithic steps/s | distributed/monolithic '
                '| latency p50/p99/max [µs] | CPU per step [µs], all nodes | '
                f"CPU ceiling on {c['nproc']} cores [steps/s] |", '|---' * 8 + '|']
        for k, v in res['lockstep'].items():
            mono = res['monolithic'].get(k)
            lat = v['latency_us']
            cpu = v.get('cpu_us_per_step')
            ceiling = (f"{cpu_ceiling_steps_per_s(cpu['median'], c['nproc']):.0f}"
                       if cpu else '–')
            out.append(f"| {k} | {_ms(v['steps_per_s'])} | "
                       f"{v['real_time_factor']['median']:.3f} | "
                       f"{_ms(mono['steps_per_s']) if mono else '–'} | "
                       f"{res['ratios'].get(k, float('nan')):.3f} | "
                       f"{lat['p50']['median']:.0f} / {lat['p99']['median']:.0f} / "
                       f"{lat['max']['median']:.0f} | {_ms(cpu) if cpu else '–'} | {ceiling} |")
        out += ['', 'CPU ceiling = cores / CPU per step: the throughput if the loop kept every '
                'core busy at its measured cost per step. Where steps/s is close to it the '
                'loop is CPU-bound, and only a cheaper step (less work per message, fewer '
                'messages) raises it; where far below, the barrier\'s waiting is the limit.']
        ab = res['executor_ab']
        out += ['', '### Executor A/B (N5-ppd lockstep, alternating runs)', '',
                '| executor | steps/s | latency p50 [µs] |', '|---|---|---|']
        for name in ('single', 'lean'):
            lat = ab[name]['latency_us']
            out.append(f"| {name} | {_ms(ab[name]['steps_per_s'])} | "
                       f"{lat['p50']['median']:.0f} |" if lat else f'| {name} | – | – |')
        out.append(f"\nlean / single = {ab['ratio']:.2f}")
        if 'native_ab' in res:
            out += _cpu_ab_table(
                res['native_ab'], 'Compiled / Python A/B (N5-ppd lockstep, alternating runs: '
                'LOWER_BODY_ACCELERATION=compiled, the default, or python)', 'loop',
                'compiled / Python')
        out += ['', '### Set-point look-ahead A/B (N5 lockstep, alternating runs)', '',
                '| mode | look-ahead | steps/s | latency p50 / p99 [µs] |', '|---|---|---|---|']
        for mode, ab in res.get('lookahead_ab', {}).items():
            for name in ('lookahead 0', 'lookahead 1'):
                lat = ab[name]['latency_us']
                out.append(f"| {mode} | {name[-1]} | {_ms(ab[name]['steps_per_s'])} | "
                           f"{lat['p50']['median']:.0f} / {lat['p99']['median']:.0f} |"
                           if lat else f'| {mode} | {name[-1]} | – | – |')
            out.append(f"| {mode} | 1 / 0 | {ab['ratio']:.2f}× | |")
        if 'feed_ab' in res:
            ab = res['feed_ab']
            out += ['', '### Master state feed A/B (N5-ppd lockstep, alternating runs)', '',
                    '| the master reads | steps/s | master CPU % |', '|---|---|---|']
            for name in ('every step', 'task rate'):
                cpu = ab[name].get('cpu_percent', {}).get('master')
                out.append(f"| {name} | {_ms(ab[name]['steps_per_s'])} | "
                           f"{cpu['median']:.0f} |" if cpu else
                           f"| {name} | {_ms(ab[name]['steps_per_s'])} | – |")
            out.append(f"\ntask rate / every step = {ab['ratio']:.2f}")
        if 'ground_ab' in res:
            out += ['', '### Walking on the ground: lockstep with contacts (N10, W2 N12, '
                    'distributed, alternating runs)', '',
                    '| mode | run | steps/s | RTF @1 kHz | sim CPU % | CPU per step [ms], '
                    'all nodes |', '|---|---|---|---|---|---|']
            for mode, ab in res['ground_ab'].items():
                for name, v in ab.items():
                    if name == 'ratio':
                        continue
                    cpu = v.get('cpu_percent', {})
                    sps = v['steps_per_s']['median']
                    total = sum(c['median'] for c in cpu.values())
                    sim = cpu.get('lower_body_sim')
                    out.append(f"| {mode} | {name} | {_ms(v['steps_per_s'])} | "
                               f"{v['real_time_factor']['median']:.3f} | "
                               f"{sim['median'] if sim else float('nan'):.0f} | "
                               f"{total / sps * 10 if sps else float('nan'):.2f} |")
                out.append(f"| {mode} | ground / fixed | {ab['ratio']:.2f}× | | | |")
        if 'flood_ab' in res:
            out += ['', '### Sender checks under a foreign 10 kHz effort flood (N5-ppd, '
                    'alternating runs)', '',
                    '| clock | foreign writer | steps/s | deadline-miss rate | sim CPU % | '
                    'sim CPU per step [µs] |', '|---|---|---|---|---|---|']
            for clock, ab in res['flood_ab'].items():
                for name in ('none', 'foreign 10 kHz, unread', 'foreign 10 kHz'):
                    v = ab[name]
                    cpu = v.get('cpu_percent', {}).get('lower_body_sim')
                    rate = v['steps_per_s']['median']
                    cells = (f"{_ms(v['steps_per_s'])} | {_ms(v['deadline_miss_rate'])} | "
                             f"{cpu['median']:.0f} | {cpu['median'] * 1e4 / rate:.0f}"
                             if cpu and rate else '– | – | – | –')
                    out.append(f'| {clock} | {name} | {cells} |')
            out.append('\nThe flooder is a process of its own on the same cores (about 40 % '
                       'of one at 10 kHz), so steps/s carry its CPU; the sim\'s CPU per '
                       'step is what receiving and dropping the samples costs.')
        out += ['', '### Real-time mode (wall-clock sim; N = 5, ppd)', '',
                '| rate | deadline-miss rate | sensor→command latency p50 / p99 / max [µs] |',
                '|---|---|---|']
        for k, v in res['realtime'].items():
            lat = v['latency_us']
            out.append(f"| {k} | {_ms(v['deadline_miss_rate'])} | "
                       + (f"{lat['p50']['median']:.0f} / {lat['p99']['median']:.0f} / "
                          f"{lat['max']['median']:.0f} |" if lat else '– |'))
        ab = res.get('scheduling_ab')
        if ab and 'refused' in ab:
            out += ['', f"Real-time scheduling A/B not run: {ab['refused']}."]
        elif ab:
            out += ['', '### Real-time scheduling A/B (1 kHz, N5-ppd, alternating runs: the '
                    f'default scheduler, or SCHED_FIFO {FIFO_PRIORITY} for every thread of the '
                    'nodes named; `--rt-priority` is the last)', '',
                    '| scheduler | deadline-miss rate | latency p50 / p99 / max [µs] |',
                    '|---|---|---|']
            for name, v in ab.items():
                if name == 'ratio':
                    continue
                lat = v['latency_us']
                out.append(f"| {name} | {_ms(v['deadline_miss_rate'])} | "
                           + (f"{lat['p50']['median']:.0f} / {lat['p99']['median']:.0f} / "
                              f"{lat['max']['median']:.0f} |" if lat else '– |'))
        out += ['', '### Scaling (synthetic N-joint lockstep stack, mock plant; see '
                '`bench/synthetic.py`)', '', '| N | steps/s | µs per step | latency p50 [µs] |',
                '|---|---|---|---|']
        for k, v in res['scaling'].items():
            lat = v['latency_us']
            out.append(f"| {k[1:]} | {_ms(v['steps_per_s'])} | "
                       f"{v['us_per_step'] or float('nan'):.0f} | "
                       f"{lat['p50']['median']:.0f} |" if lat else f"| {k[1:]} | 0 | – | – |")
        out += ['', '### Cost per node (CPU % of one core over the window, peak RSS, '
                'wake-ups per step: voluntary context switches of all its threads)', '',
                '| config | node | CPU % | peak RSS [MB] | wakes/step |', '|---|---|---|---|---|']
        for group in ('lockstep', 'realtime', 'scaling'):
            for k, v in res[group].items():
                wakes = v.get('wakes_per_step', {})
                for node, cpu in v['cpu_percent'].items():
                    w = f"{wakes[node]['median']:.1f}" if node in wakes else '–'
                    out.append(f"| {group} {k} | {node} | {cpu['median']:.0f} | "
                               f"{v['peak_rss_mb'][node]:.0f} | {w} |")
    else:
        out += ['### Monolithic baseline', '', '| config | steps/s |', '|---|---|']
        out += [f"| {k} | {_ms(v['steps_per_s'])} |" for k, v in res['monolithic'].items()]
    if 'packet_loss' in res:
        pl = res['packet_loss']
        out += ['', '### Real time with packet loss (two hosts, paper experiment 1 s, right '
                'leg)', '']
        if 'refused' in pl:
            out.append(f"Not run: {pl['refused']}.")
        else:
            ratios = pl['ratios']
            spread = (f"{statistics.median(ratios):.2f} [{min(ratios):.2f}–{max(ratios):.2f}]"
                      if ratios else '–')
            out.append(f"At {pl['loss']:.0%} of the UDP between the hosts dropped: RMS "
                       f"tracking error {spread} × the lossless run's (goal ≤ 1.5); "
                       f"{pl['completed']} of {pl['runs']} lossy runs completed (the rest "
                       'stopped safely).')
    if 'contacts' in res:
        out += ['', '### The physics step with and without contacts (one process, both legs '
                'driven by a PD about the walk\'s start posture)', '',
                '| base | what touches | contact points | µs per step | ratio to fixed |',
                '|---|---|---|---|---|']
        from lower_body_tools.bench.contacts import BASES
        for base, v in res['contacts'].items():
            ratio = v.get('ratio_to_fixed')
            out.append(f"| {base} | {BASES[base]} | {v['contact_points']} | "
                       f"{_ms(v['us_per_step'])} | {f'{ratio:.1f}' if ratio else '1'} |")
    out += ['', '### Compute (µs per call, from Python, timeit)', '', '| function | µs |',
            '|---|---|']
    out += [f'| {k} | {_ms(v)} |' for k, v in res['compute_us'].items()]
    if 'tracking' in res:
        t = res['tracking']
        rms = t['rms_error_rad']
        out += ['', f"### Tracking, RMS error [rad] ({t['runner']})", '',
                '| joint | pybullet POSITION_CONTROL | ppd | ctc |', '|---|---|---|---|']
        for j in rms['ppd']:
            out.append(f"| {j} | {rms['pybullet_position_control'][j]:.2e} | "
                       f"{rms['ppd'][j]:.2e} | {rms['ctc'][j]:.2e} |")
        g = t['peer_gains']
        out += ['', 'Peer gains: positionGain = ω_n·dt (ω_n the designed servo frequency of '
                'the joint), velocityGain = 1, force = peak link torque. Per joint '
                '(positionGain, force [N·m]): ' + ', '.join(
                    f"{j} ({g['position_gain'][j]:.3f}, {g['force_limit_nm'][j]:.0f})"
                    for j in g['position_gain'])]
    return '\n'.join(out) + '\n'


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    p = argparse.ArgumentParser(prog='python -m lower_body_tools.bench',
                                description=__doc__.split('\n\n')[0])
    p.add_argument('--out', default='runs/bench', help='folder for bench.json and bench.md')
    p.add_argument('--quick', action='store_true', help='~1-minute smoke run')
    p.add_argument('--repeat', type=int, default=None, help='runs per timed figure')
    p.add_argument('--pure-only', action='store_true', help='skip the DDS parts')
    args = p.parse_args(argv)
    res = collect(args.quick, args.repeat, args.pure_only)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / 'bench.json').write_text(json.dumps(res, indent=1, default=_json_default))
    md = tables(res)
    (out / 'bench.md').write_text('# Benchmark\n\n' + md)
    print(md)
    print(f'bench: wrote {out / "bench.json"} and {out / "bench.md"} '
          f'({res["bench_wall_s"]:.0f} s)')
    return 0


def _json_default(x):
    if dataclasses.is_dataclass(x):
        return dataclasses.asdict(x)
    return float(x)


if __name__ == '__main__':
    sys.exit(main())
