"""Runs of the paper's experiment on the flexible robot (sim ``links: flexible``), and what
the resonance and gear-ratio studies measure in them (docs/flexible-links.md).

One run is the ordinary stack in lockstep with the recorder: one process per node through
the launcher (:class:`~lower_body_bringup.launcher.Launcher`, as ``lower_body_launch``
starts it), or, where a test needs the speed, every node in this process
(:func:`~lower_body_bringup.inprocess.run_inprocess`; the same run bit for bit). Its
figures come from the recording alone (:mod:`.flex_recording`): the encoders and the
link side the sim publishes, and each slave's servo state. A study's runs go through
:func:`run_cases`, several at once, each stack on its own ROS domain.
"""
from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from lower_body_bringup.flex_recording import read_study
from lower_body_bringup.stack import StackSpec
from lower_body_control.gain_design import design_gains, natural_frequency_at_ratio
from lower_body_description.actuators import ActuatorParams, load_actuators
from lower_body_description.paths import ENV_VAR
from lower_body_msgs_py.joints import ALL_JOINTS

#: After the 5-s motion the master holds the end posture this long [s]: the window of the
#: residual vibration (from RESIDUAL_FROM_S after the end).
SETTLE_S = 0.8
RESIDUAL_FROM_S = 0.1
#: A run is unstable when a link leaves its desired motion by more than this [rad] or its
#: residual vibration does not decay (see :func:`run_metrics`).
DIVERGED_RAD = 0.5
#: The series end this long before the master's end of the run [s]: the steps the stack
#: publishes while it stops (more through the launcher than in one process) are left out,
#: so both runners' figures cover the same steps.
END_MARGIN_S = 0.01


@contextlib.contextmanager
def description_dir(path: str | Path | None) -> Iterator[None]:
    """``LOWER_BODY_DESCRIPTION_DIR`` set to ``path`` meanwhile (None: left as it is)."""
    if path is None:
        yield
        return
    old = os.environ.get(ENV_VAR)
    os.environ[ENV_VAR] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(ENV_VAR, None)
        else:
            os.environ[ENV_VAR] = old


def slave_overrides(omega_n: Mapping[str, float], zeta: Mapping[str, float] | None = None
                    ) -> dict[str, dict[str, Any]]:
    """StackSpec ``extra`` entries giving each slave its own ω_n (and ζ)."""
    out = {}
    for j, w in omega_n.items():
        out[f'slave:{j}'] = {'natural_frequency_rad_s': float(w)}
        if zeta is not None:
            out[f'slave:{j}']['damping_ratio'] = float(zeta[j])
    return out


def omega_n_at_ratio(joints, ratio: float,
                     actuators: Mapping[str, ActuatorParams] | None = None) -> dict[str, float]:
    """ω_n = ratio·ω_res per joint, ω_res from the actuator records (Eq. 36)."""
    recs = actuators or load_actuators(joints=list(joints))
    return {j: natural_frequency_at_ratio(recs[j], ratio) for j in joints}


@dataclass
class FlexRun:
    """One run's series (rows: steps, columns: ``joints``) and its wall time."""

    name: str
    joints: tuple[str, ...]
    t_s: np.ndarray
    desired_rad: np.ndarray
    motor_rad: np.ndarray           # the motor side θ_m (link units), true value (rigid: q)
    link_rad: np.ndarray            # the link side q (rigid: the encoder, all it publishes)
    encoder_rad: np.ndarray         # what the slave read
    current_a: np.ndarray
    voltage_v: np.ndarray
    saturated: np.ndarray
    wall_s: float
    duration_s: float
    recording: str | None = None
    info: dict = field(default_factory=dict)
    #: The motor reference the slaves tracked (their servo state's desired motion), where it
    #: is not the link's desired motion: with the master's sag compensation, θ_d = q_d +
    #: g(q_d)/k. None: ``desired_rad``.
    reference_rad: np.ndarray | None = None

    @property
    def servo_reference_rad(self) -> np.ndarray:
        """What the slaves tracked: the reference of the motor-side error."""
        return self.desired_rad if self.reference_rad is None else self.reference_rad


def launch(spec: StackSpec, timeout_s: float) -> tuple[int, list[str]]:
    """Run ``spec`` through the launcher, one process per node, until the master ends the
    task; returns the launcher's exit code and the error lines the nodes logged."""
    from lower_body_bringup.launcher import Launcher, LogLines

    lines = LogLines()
    launcher = Launcher(spec, quiet=True, log=lines)
    launcher.start()
    return launcher.wait(timeout_s=timeout_s), lines


def springs(zeta_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's spring k [N·m/rad] and structural damper c [N·m·s/rad] as the flexible
    sim builds them (``ALL_JOINTS`` order), from the records now in force."""
    from lower_body_sim.physics import FlexibleJoint

    recs = load_actuators()
    flex = [FlexibleJoint.from_record(recs[j], zeta_s) for j in ALL_JOINTS]
    return (np.array([f.stiffness_nm_rad for f in flex]),
            np.array([f.structural_damping_nm_s_rad for f in flex]))


def run_flexible(name: str, folder: Path | None, *, joints_extra: dict | None = None,
                 sim: dict | None = None, links: str = 'flexible', duration_s: float = 5.0,
                 settle_s: float = SETTLE_S, description: str | Path | None = None,
                 legs: str = 'right', timeout_s: float = 300.0,
                 in_process: bool = False, link_compensation: str = 'none') -> FlexRun:
    """The paper's experiment (ppd, lockstep) on the ``links`` robot through the launcher
    (``in_process``: every node in this process); ``folder`` gets ``recording.mcap`` (a
    temporary file where None), from which the series are read. ``link_compensation``: the
    master's (``sag``: the motor reference q_d + g(q_d)/k)."""
    import tempfile

    from lower_body_sim.config import SimSettings

    tmp = None
    if folder is None:
        tmp = tempfile.TemporaryDirectory()
        folder = Path(tmp.name)
    folder.mkdir(parents=True, exist_ok=True)
    record = folder / 'recording.mcap'
    extra = {'sim': {'links': links, **(sim or {})}, **(joints_extra or {})}
    spec = StackSpec(legs=legs, mode='ppd', task='paper', duration_s=duration_s,
                     settle_s=settle_s, record=str(record), extra=extra,
                     link_compensation=link_compensation)
    zeta_s = extra['sim'].get('structural_damping_ratio', SimSettings.structural_damping_ratio)
    info: dict[str, Any] = {'runner': 'in-process' if in_process else 'launcher',
                            'link_compensation': link_compensation}
    t0, started = time.monotonic(), time.time()
    try:
        with description_dir(description):
            omega_res = resonance_of(spec.joints)
            k, c = springs(zeta_s)
            info['encoder_step_rad'] = encoder_steps(spec.joints)
            if in_process:
                from lower_body_bringup.inprocess import run_inprocess
                run_inprocess(spec, timeout_s=timeout_s)
            else:
                info['exit_code'], info['errors'] = launch(spec, timeout_s)
                if info['exit_code'] != 0:  # the figures still come from what was recorded
                    print(f'flex_study: {name}: the launcher exited with code '
                          f'{info["exit_code"]}; the nodes\' last errors: '
                          + ' / '.join(info['errors'][-3:]), flush=True)
            wall = time.monotonic() - t0
        ended = time.time()
        info['omega_res'] = [omega_res[j] for j in spec.joints]
        run = read_run(name, record, spec.joints, spec.flexible_links, duration_s, settle_s,
                       (k, c), wall, info)
        first, last = (ns * 1e-9 for ns in run.info['recorded_ns'])
        run.info['phases_s'] = {'start-up': first - started, 'run': last - first,
                                'shut-down': ended - last, 'analysis': time.time() - ended}
    finally:
        if tmp is not None:
            tmp.cleanup()
    if tmp is not None:
        run.recording = None
    return run


@dataclass(frozen=True)
class Case:
    """One run of a study: :func:`run_flexible`'s name, folder and keyword arguments; its
    series go to ``folder/series.npz``."""

    name: str
    folder: Path
    kwargs: dict = field(default_factory=dict)


def _run_case(case: Case) -> FlexRun:
    run = run_flexible(case.name, case.folder, **case.kwargs)
    save_run(run, case.folder / 'series.npz')
    return run


def _use_domain(domains) -> None:  # a worker's initializer: the next domain of the queue
    os.environ['ROS_DOMAIN_ID'] = str(domains.get())


#: Cases a study runs at once by default: two stacks on two cores keep the cores busier
#: than one, whose lockstep round trips leave them partly idle (docs/flexible-links.md).
WORKERS = 2


def run_cases(cases: list[Case], workers: int = WORKERS, log=print) -> list[FlexRun]:
    """Every case (in order), ``workers`` at once, each in a worker process whose stacks
    use their own ROS domain: the first this process's, the others reserved
    (:func:`~lower_body_bringup.domains.reserve_domain`), so the stacks do not see each
    other. In lockstep a run does not depend on what else the machine runs: the same
    recordings as one after the other. ``log`` gets a line per finished run."""
    if workers <= 1 or len(cases) <= 1:
        runs = []
        for case in cases:
            runs.append(_run_case(case))
            log(f'{case.name}: {runs[-1].wall_s:.1f} s wall')
        return runs
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from lower_body_bringup.domains import release_domain, reserve_domain

    own = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    reserved, skipped = [], []
    while len(reserved) < min(workers, len(cases)) - 1:
        d = reserve_domain()
        (skipped if d == own else reserved).append(d)
    for d in skipped:
        release_domain(d)
    ctx = multiprocessing.get_context('spawn')  # a fresh interpreter: no inherited DDS state
    queue = ctx.Queue()
    for d in (own, *reserved):
        queue.put(d)
    runs: list[FlexRun | None] = [None] * len(cases)
    try:
        with ProcessPoolExecutor(1 + len(reserved), mp_context=ctx, initializer=_use_domain,
                                 initargs=(queue,)) as pool:
            pending = {pool.submit(_run_case, case): n for n, case in enumerate(cases)}
            for done in as_completed(pending):
                n = pending[done]
                runs[n] = done.result()
                log(f'{cases[n].name}: {runs[n].wall_s:.1f} s wall')
    finally:
        for d in reserved:
            release_domain(d)
    return runs


def timing_lines(walls: Mapping[str, float], runs: list[FlexRun], workers: int,
                 load_at_start: tuple[float, ...], load_at_end: tuple[float, ...]) -> list[str]:
    """The report's timing: the wall times of ``walls``, where a run's time went (its
    ``phases_s``: start-up, the run, shut-down, reading the recording), the machine's load."""
    lines = [f'- {len(runs)} runs, {min(workers, len(runs))} at once (each stack on its own '
             'ROS domain)', *(f'- {k}: {v:.1f} s wall' for k, v in walls.items())]
    phases = [r.info['phases_s'] for r in runs if 'phases_s' in r.info]
    if phases:
        what = {'start-up': 'start-up (the launch to the first step recorded)',
                'run': 'the run (the first to the last step recorded)',
                'shut-down': 'shut-down (to the launcher\'s exit)',
                'analysis': 'reading the recording'}
        lines.append('- per run, mean (largest) [s wall]: ' + '; '.join(
            f'{what[k]} {np.mean([p[k] for p in phases]):.1f} '
            f'({max(p[k] for p in phases):.1f})' for k in what))
    load = ', '.join(f'{x:.1f}' for x in load_at_start)
    lines.append(f'- machine: {os.cpu_count()} CPUs; load average (1, 5, 15 min) {load} at the '
                 'start, ' + ', '.join(f'{x:.1f}' for x in load_at_end) + ' at the end')
    return lines


def read_run(name: str, record: Path, joints, flexible: bool, duration_s: float,
             settle_s: float, spring: tuple[np.ndarray, np.ndarray], wall_s: float = math.nan,
             info: dict | None = None) -> FlexRun:
    """A run's series from its recording (``spring``: every joint's k and c; ``info`` has
    the joints' ``omega_res`` and the master's ``link_compensation``), up to
    :data:`END_MARGIN_S` before the master's end."""
    s = read_study(record, joints, flexible, *spring)
    info = {**(info or {}), 'recorded_ns': s.recorded_ns}
    rows = s.t_s <= duration_s + settle_s - END_MARGIN_S
    desired, reference = s.desired_rad[rows], None
    if info.get('link_compensation', 'none') == 'sag':  # the slaves tracked θ_d
        from lower_body_bringup.flex_sag import link_desired
        desired, reference = link_desired(joints, desired, spring[0]), desired
    return FlexRun(name, tuple(joints), s.t_s[rows], desired, s.motor_rad[rows],
                   s.link_rad[rows], s.encoder_rad[rows], s.current_a[rows],
                   s.voltage_v[rows], s.saturated[rows], wall_s, duration_s, str(record),
                   info, reference)


def save_run(run: FlexRun, path: Path) -> None:
    """The run's series as ``.npz`` (for plots and later analysis)."""
    np.savez_compressed(path, t_s=run.t_s, desired_rad=run.desired_rad, motor_rad=run.motor_rad,
                        link_rad=run.link_rad, encoder_rad=run.encoder_rad,
                        current_a=run.current_a, voltage_v=run.voltage_v,
                        saturated=run.saturated, joints=np.array(run.joints),
                        omega_res=np.array(run.info['omega_res']),
                        **({} if run.reference_rad is None
                           else {'reference_rad': run.reference_rad}))


@dataclass(frozen=True)
class JointFigures:
    """What a study reports of one joint in one run (rad, A, V)."""

    joint: str
    rms_link_error_rad: float      # over the motion [0, T]
    rms_motor_error_rad: float     # the same, as the encoder saw it
    max_link_error_rad: float
    residual_vibration_rad: float  # the largest |θ_m − q| less its slow part, [T + 0.1 s, end]
    #                                (rigid: the link angle above ω_res)
    residual_decay: float          # late half's amplitude / early half's (< 1: decaying)
    ringing_rad: float             # RMS of the spring deflection θ_m − q above RINGING_FROM·ω_res
    #                                (t ≥ 0.2 s): vibration of the link against the motor
    peak_current_a: float
    peak_voltage_v: float
    saturated_fraction: float
    stable: bool


#: The ringing band: the link error's spectrum from this fraction of ω_res up (the 5-s
#: quintic's own content is below 2 rad/s; the flexible modes are at ω_res and above).
RINGING_FROM = 0.4
#: ... measured from this time on [s] to the end of the run.
RINGING_AFTER_S = 0.2


def _high_pass_biquad(x: np.ndarray, w0: float, q: float) -> np.ndarray:
    """One second-order high-pass section (the audio cookbook's), run forward, started at
    rest on x[0]."""
    alpha, c = math.sin(w0) / (2 * q), math.cos(w0)
    a0 = 1 + alpha
    b0, b1, b2 = (1 + c) / 2 / a0, -(1 + c) / a0, (1 + c) / 2 / a0
    a1, a2 = -2 * c / a0, (1 - alpha) / a0
    y = np.zeros(x.size)
    x1 = x2 = float(x[0])
    y1 = y2 = 0.0
    for k, xk in enumerate(x.tolist()):
        yk = b0 * xk + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
        x2, x1, y2, y1 = x1, xk, y1, yk
        y[k] = yk
    return y


def band_pass(x: np.ndarray, dt: float, omega_from: float) -> np.ndarray:
    """The part of ``x`` (sampled every ``dt``) above ``omega_from`` rad/s: a 4th-order
    Butterworth high-pass run forwards and backwards (zero phase, 8th order in all) on ``x``
    less its quadratic trend. Its start-up transients sit in the first and last few
    periods of ``omega_from``: :data:`EDGE_S` is left out where it is used."""
    n = x.size
    if n < 4:
        return np.zeros(n)
    k = np.arange(n, dtype=float)
    y = x - np.polyval(np.polyfit(k, x, 2), k)
    w0 = min(omega_from * dt, 0.99 * math.pi)
    for _ in range(2):  # forwards, then backwards
        for q in (0.5412, 1.3066):  # the two sections of a 4th-order Butterworth
            y = _high_pass_biquad(y, w0, q)
        y = y[::-1]
    return y


#: A reading that toggles between two encoder counts, band-passed, peaks near a full count
#: (the filter's overshoot on top): the residual vibration of a quantised link angle (the
#: rigid sim's) counts as quantisation below this many counts.
QUANTISED_FLOOR = 1.5
#: What band-passed series leave out at each end [s]: what is left of a slow signal's
#: leakage sits there.
EDGE_S = 0.05


def band_rms(x: np.ndarray, dt: float, omega_from: float) -> float:
    """RMS of :func:`band_pass` of ``x``, ``EDGE_S`` left out at both ends."""
    edge = round(EDGE_S / dt)
    y = band_pass(x, dt, omega_from)[edge:x.size - edge]
    return float(np.sqrt(np.mean(y ** 2))) if y.size else math.nan


def _amplitude(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else math.nan


def joint_figures(run: FlexRun, j: int) -> JointFigures:
    """The figures of ``run``'s joint column ``j`` (see :class:`JointFigures`)."""
    t, T = run.t_s, run.duration_s
    motion = t <= T + 1e-9
    e_link = run.desired_rad[:, j] - run.link_rad[:, j]
    e_motor = run.servo_reference_rad[:, j] - run.encoder_rad[:, j]
    after = t >= T + RESIDUAL_FROM_S
    finite = bool(np.all(np.isfinite(run.link_rad[:, j])))
    dt = float(np.median(np.diff(t)))
    omega_from = RINGING_FROM * run.info['omega_res'][j]
    deflection = run.motor_rad[:, j] - run.link_rad[:, j]
    rigid = not np.any(deflection)
    if not finite:
        x = np.full(1, np.inf)
    elif rigid:  # no spring: the link angle above ω_res (the servo's approach, at ω_n ≤ ω_res
        # in the designs here, is no vibration; the sampled loop's instability is faster)
        edge = round(EDGE_S / dt)
        x = band_pass(run.link_rad[after, j], dt, run.info['omega_res'][j])[edge:-edge]
    else:  # the link against the motor: the spring deflection less its slow (quadratic) part
        y = deflection[after]
        k = np.arange(y.size, dtype=float)
        x = y - np.polyval(np.polyfit(k, y, 2), k) if y.size > 3 else y
    half = x.size // 2
    early, late = _amplitude(x[:half]), _amplitude(x[half:])
    residual = _amplitude(x)
    decay = late / early if early > 0 else 0.0
    max_err = float(np.max(np.abs(e_link))) if finite else math.inf
    late = t >= RINGING_AFTER_S  # the start's own transient (the servo meets the preloaded
    # spring) is not the motion's ringing
    ringing = (band_rms((e_link if rigid else deflection)[late], dt, omega_from) if finite
               else math.inf)
    count = 2e-5  # about an encoder count: below it, a steady limit cycle is quantisation
    if rigid:  # the link angle is the encoder's reading: its floor is the joint's count
        steps = run.info.get('encoder_step_rad') or [0.0] * len(run.joints)
        count = max(count, QUANTISED_FLOOR * steps[j])
    # at rest after the motion a stable servo is far from its current limit: a current
    # saturating there is a limit cycle (the loop's instability held by the driver)
    chatter = float(np.mean(run.saturated[after, j])) if after.any() else 0.0
    stable = (finite and max_err < DIVERGED_RAD and chatter < 0.01
              and (decay < 0.8 or residual < count))
    return JointFigures(
        run.joints[j], float(np.sqrt(np.mean(e_link[motion] ** 2))),
        float(np.sqrt(np.mean(e_motor[motion] ** 2))), max_err, residual, decay, ringing,
        float(np.max(np.abs(run.current_a[:, j]))), float(np.max(np.abs(run.voltage_v[:, j]))),
        float(np.mean(run.saturated[:, j])), stable)


def run_figures(run: FlexRun) -> list[JointFigures]:
    """:func:`joint_figures` of every joint of the run."""
    return [joint_figures(run, j) for j in range(len(run.joints))]


def encoder_steps(joints) -> list[float]:
    """Each joint's encoder count at the link, 2π/(N η) [rad], from the records."""
    recs = load_actuators(joints=list(joints))
    return [2.0 * math.pi / (recs[j].encoder_counts_per_rev * recs[j].gear_ratio)
            for j in joints]


def resonance_of(joints) -> dict[str, float]:
    """ω_res (rad/s) of each joint, from the records (Eq. 36)."""
    recs = load_actuators(joints=list(joints))
    return {j: design_gains(recs[j]).omega_res for j in joints}
