"""The distributed stack under the launcher (one process per node, no recorder), timed.

The sim's :class:`~lower_body_sim.probe.StepProbe` writes, at exit, the wall time at which it
published every step and the sensor -> command latency of that step (until the last driven
joint's command arrived). The bench starts the stack, waits until the sim says it starts
stepping, skips ``warmup_s`` (start-up transients, DDS discovery), measures for
``window_s`` and stops the stack: steps/s and latencies come from the samples inside the
window, CPU % (utime + stime over the window) and peak RSS (VmHWM) from /proc per node.
"""
from __future__ import annotations

import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lower_body_bringup.launcher import Launcher
from lower_body_bringup.stack import StackSpec
from lower_body_tools.bench.procstat import context_switches, cpu_seconds, peak_rss_mb

#: The bench's ground walk: 60 steps, 25 s of sim time, more than a window at any speed.
GROUND_WALK_STEPS = 60


class _StartWatch:
    """The launcher's log sink: remembers when the sim starts stepping, keeps errors."""

    def __init__(self):
        self.started = threading.Event()
        self.errors: list[str] = []

    def write(self, text: str) -> None:
        if 'every subscriber is here' in text:
            self.started.set()
        if 'ERROR' in text or 'Traceback' in text or 'Error' in text:
            self.errors.append(text.strip())

    def flush(self) -> None:
        pass


@dataclass
class StackRun:
    """One timed run of the distributed stack."""

    legs: str
    mode: str
    clock_mode: str
    dt_s: float
    window_s: float
    steps: int
    steps_per_s: float
    latency_us: dict[str, float]
    deadline_miss_rate: float
    cpu_percent: dict[str, float] = field(default_factory=dict)
    peak_rss_mb: dict[str, float] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    #: Voluntary context switches of all a node's threads (Python, Fast DDS's shared-memory
    #: listener and event threads) per step: how often the node went to sleep and woke.
    wakes_per_step: dict[str, float] = field(default_factory=dict)


def run_stack(legs: str = 'right', mode: str = 'ppd', clock_mode: str = 'lockstep',
              dt_s: float = 1e-3, warmup_s: float = 1.0, window_s: float = 5.0,
              start_timeout_s: float = 90.0, extra: dict | None = None,
              env: dict[str, str] | None = None, flood_hz: int = 0,
              flood_joint: str = 'right_knee_pitch', task: str = 'paper',
              base: str = 'fixed', robot: str = 'paper') -> StackRun:
    """Start sim + master + slaves through the launcher, measure ``window_s``, stop.

    ``env``: environment variables for the nodes (e.g. ``LOWER_BODY_EXECUTOR``);
    ``flood_hz``: a foreign writer floods ``flood_joint``'s effort commands at this rate
    from the start of stepping on (:mod:`.flood`); ``task`` and ``base``: the master's
    task and the sim's base (``ground_walk`` on ``planarized``: the walk on the ground,
    :data:`GROUND_WALK_STEPS` steps, longer than any window).
    """
    import os
    with tempfile.TemporaryDirectory(prefix='lower_body_bench_') as tmp:
        probe = str(Path(tmp) / 'probe.npz')
        overrides = {role: dict(v) for role, v in (extra or {}).items()}
        overrides.setdefault('sim', {}).update(probe_output=probe, dt_s=dt_s)
        if task == 'ground_walk':
            overrides.setdefault('master', {}).setdefault('walk_steps', GROUND_WALK_STEPS)
        spec = StackSpec(legs=legs, mode=mode, clock_mode=clock_mode, task=task,
                         duration_s=600.0, exit_when_done=False, base=base, robot=robot,
                         extra=overrides)
        watch = _StartWatch()
        launcher = Launcher(spec, log=watch)
        saved = {k: os.environ.get(k) for k in (env or {})}
        os.environ.update(env or {})
        try:
            launcher.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        flood = None
        try:
            if not watch.started.wait(start_timeout_s):
                raise RuntimeError(f'bench: the stack did not start within {start_timeout_s} s: '
                                   f'{watch.errors[-5:]}')
            if flood_hz:
                from lower_body_tools.bench.flood import start as start_flood
                flood = start_flood(flood_hz, flood_joint)
            time.sleep(warmup_s)
            pids = {c.spec.name: c.process.pid for c in launcher.children}
            cpu0 = {n: cpu_seconds(p) for n, p in pids.items()}
            ctx0 = {n: sum(context_switches(p).values()) for n, p in pids.items()}
            w0 = time.perf_counter_ns()
            time.sleep(window_s)
            w1 = time.perf_counter_ns()
            cpu1 = {n: cpu_seconds(p) for n, p in pids.items()}
            ctx1 = {n: sum(context_switches(p).values()) for n, p in pids.items()}
            rss = {n: peak_rss_mb(p) for n, p in pids.items()}
        finally:
            if flood is not None:
                flood.terminate()
                flood.wait(10)
            launcher.stop()
        data = np.load(probe)
        pub, lat = data['published_ns'], data['latency_ns']
    wall = (w1 - w0) * 1e-9
    inside = (pub >= w0) & (pub < w1)
    lat_us = lat[inside] * 1e-3
    # Steps published in the window: lockstep answers every step, so the samples count them;
    # in real time the timer publishes each step and a step without a full answer is a miss.
    if clock_mode == 'lockstep':
        steps = int(inside.sum())
        miss = 0.0
    else:
        steps = int(round(wall / dt_s))
        on_time = int((lat_us <= dt_s * 1e6).sum())
        miss = 1.0 - on_time / steps if steps else 1.0
    stats = ({'p50': float(np.percentile(lat_us, 50)), 'p99': float(np.percentile(lat_us, 99)),
              'max': float(lat_us.max())} if lat_us.size else {})
    cpu = {n: 100.0 * (cpu1[n] - cpu0[n]) / wall for n in pids}
    wakes = {n: (ctx1[n] - ctx0[n]) / steps if steps else float('nan') for n in pids}
    return StackRun(legs, mode, clock_mode, dt_s, wall, steps, steps / wall, stats, miss,
                    cpu, rss, watch.errors[-5:], wakes)


def run_synthetic(n: int, warmup_s: float = 1.0, window_s: float = 4.0,
                  start_timeout_s: float = 90.0) -> StackRun:
    """The synthetic N-joint stack (:mod:`.synthetic`): sim, master, N slaves, timed."""
    import os
    import subprocess
    import sys
    with tempfile.TemporaryDirectory(prefix='lower_body_bench_') as tmp:
        probe = str(Path(tmp) / 'probe.npz')
        base = [sys.executable, '-m', 'lower_body_tools.bench.synthetic']
        cmds = {'sim': base + ['sim', str(n), probe], 'master': base + ['master', str(n)]}
        cmds.update({f'slave_{i}': base + ['slave', str(n), str(i)] for i in range(n)})
        env = dict(os.environ, PYTHONUNBUFFERED='1')
        procs = {name: subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        env=env) for name, c in cmds.items()}
        watch = _StartWatch()

        def pump(stream):
            for raw in iter(stream.readline, b''):
                watch.write(raw.decode(errors='replace'))
        readers = [threading.Thread(target=pump, args=(p.stdout,), daemon=True)
                   for p in procs.values()]
        for r in readers:
            r.start()
        try:
            if not watch.started.wait(start_timeout_s):
                raise RuntimeError(f'bench: synthetic stack did not start: {watch.errors[-5:]}')
            time.sleep(warmup_s)
            cpu0 = {k: cpu_seconds(p.pid) for k, p in procs.items()}
            w0 = time.perf_counter_ns()
            time.sleep(window_s)
            w1 = time.perf_counter_ns()
            cpu1 = {k: cpu_seconds(p.pid) for k, p in procs.items()}
            rss = {k: peak_rss_mb(p.pid) for k, p in procs.items()}
        finally:
            for p in procs.values():
                p.send_signal(2)
            for p in procs.values():
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        data = np.load(probe)
        pub, lat = data['published_ns'], data['latency_ns']
    wall = (w1 - w0) * 1e-9
    inside = (pub >= w0) & (pub < w1)
    lat_us = lat[inside] * 1e-3
    stats = ({'p50': float(np.percentile(lat_us, 50)), 'p99': float(np.percentile(lat_us, 99)),
              'max': float(lat_us.max())} if lat_us.size else {})
    slaves = [k for k in procs if k.startswith('slave_')]
    cpu = {k: 100.0 * (cpu1[k] - cpu0[k]) / wall for k in ('sim', 'master')}
    each = 'slave (each: CPU mean, RSS max)'
    cpu[each] = sum(100.0 * (cpu1[k] - cpu0[k]) / wall for k in slaves) / len(slaves)
    mem = {'sim': rss['sim'], 'master': rss['master'], each: max(rss[k] for k in slaves)}
    steps = int(inside.sum())
    return StackRun(f'synthetic-{n}', 'ppd', 'lockstep', 1e-3, wall, steps, steps / wall,
                    stats, 0.0, cpu, mem, watch.errors[-5:])
