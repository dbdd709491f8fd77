"""Run reports: tracking metrics, the paper's figures, and ``report.md`` from recordings.

Everything is computed from the MCAP recording alone: each slave's state report
(``/lower_body/<joint>/state``, one per servo step) carries the measured position, the
tracking error e = q_d − q it servoed on, the effort, current and saturation flag; the run's
parameters are the recording's ``lower_body_run`` metadata.

    lower_body_report runs/2026-12-13T04-50-00/ppd/recording.mcap [more.mcap ...] --out DIR
"""
from __future__ import annotations

import argparse
import json
import math
import struct
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from lower_body_control.trajectory import PAPER_REPORTED_FINAL_ERROR_RAD
from lower_body_description.actuators import load_actuators
from lower_body_msgs_py import topics
from lower_body_msgs_py.cdr import header_stamp_ns_from_cdr
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import paper_number
from lower_body_msgs_py.values import SERVO_STATE_FIELDS
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

RUN_METADATA = 'lower_body_run'


def iter_messages(path: str | Path, topics_: list[str] | None = None,
                  log_time_order: bool = True):
    """(schema, channel, message) of a recording, in log order (``log_time_order`` False:
    in the file's order, the order the recorder wrote them, without the cost of sorting) —
    also from a file whose writer was killed before it wrote the summary (read sequentially
    up to where it ends)."""
    try:
        with open(path, 'rb') as f:
            yield from make_reader(f).iter_messages(topics=topics_,
                                                    log_time_order=log_time_order)
        return
    except (McapError, struct.error):
        pass
    with open(path, 'rb') as f:
        try:
            yield from NonSeekingReader(f).iter_messages(topics=topics_, log_time_order=False)
        except (McapError, struct.error):
            return


@dataclass(frozen=True)
class JointSeries:
    """One joint's servo reports over a run, as arrays (SI units)."""

    t_s: np.ndarray
    position_rad: np.ndarray
    error_rad: np.ndarray
    effort_nm: np.ndarray
    current_a: np.ndarray
    voltage_v: np.ndarray
    saturated: np.ndarray

    @property
    def desired_rad(self) -> np.ndarray:
        """q_d = q + e."""
        return self.position_rad + self.error_rad


@dataclass(frozen=True)
class RunTiming:
    """How the run went in time, from its recording: the /joint_states the sim published
    (their stamps and the wall time they were recorded at) and the sim's /diagnostics."""

    steps: int              # distinct /joint_states stamps
    sim_s: float            # from the first to the last of them
    wall_s: float           # recorded (wall time) between those two
    sim_values: dict        # the sim's last /diagnostics key/values ({} if none recorded)
    window_miss_percent: list  # real time: missed steps per /diagnostics report (>= 100 steps)

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.nan


@dataclass(frozen=True)
class Recording:
    """What a report needs from one recording."""

    run: dict
    joints: dict[str, JointSeries]
    timing: RunTiming | None = None


def read_recording(path: str | Path) -> Recording:
    """Load the run metadata and every joint's state series from an MCAP file."""
    rows: dict[str, list] = {}
    run: dict = {}
    try:
        with open(path, 'rb') as f:
            for meta in make_reader(f).iter_metadata():
                if meta.name == RUN_METADATA:
                    run = json.loads(meta.metadata.get('json', '{}'))
    except McapError:  # no summary (writer killed): the metadata record comes first
        with open(path, 'rb') as f:
            try:
                for record in NonSeekingReader(f).iter_metadata():
                    if record.name == RUN_METADATA:
                        run = json.loads(record.metadata.get('json', '{}'))
            except (McapError, struct.error):
                pass
    prefix, suffix = topics.NAMESPACE + '/', '/state'
    timing = _TimingReader()
    for _schema, channel, message in iter_messages(path):
        timing.add(channel.topic, message)
        if channel.topic.startswith(prefix) and channel.topic.endswith(suffix):
            joint = channel.topic[len(prefix):-len(suffix)]
            msg = deserialize_message(message.data, Float64MultiArray)
            rows.setdefault(joint, []).append(msg.data)
    return Recording(run, servo_series(rows), timing.result())


def servo_series(rows: dict[str, list]) -> dict[str, JointSeries]:
    """joint -> its series from the servo states' values (``rows``: per joint, each
    message's data in log order); re-sent steps once, in time order."""
    series = {}
    for joint, data in rows.items():
        a = np.array(data, dtype=float)
        a = a[np.argsort(a[:, 0], kind='stable')]
        _, first = np.unique(a[:, 0], return_index=True)  # re-sent steps appear once
        a = a[first]
        col = {name: a[:, k] for k, name in enumerate(SERVO_STATE_FIELDS)}
        series[joint] = JointSeries(col['stamp_s'], col['position_rad'], col['error_rad'],
                                    col['effort_nm'], col['current_a'], col['voltage_v'],
                                    col['saturated'] > 0.5)
    return series


class _TimingReader:
    """Collects :class:`RunTiming` from the messages of a recording, in log order."""

    def __init__(self):
        self._stamps: set[int] = set()
        self._first = self._last = None  # (stamp ns, log time ns)
        self._values: dict = {}
        self._windows: list[float] = []

    def add(self, topic: str, message) -> None:
        if topic == topics.JOINT_STATES:
            try:
                stamp = header_stamp_ns_from_cdr(message.data)
            except InvalidInputError:
                return
            self._stamps.add(stamp)
            if self._first is None:
                self._first = (stamp, message.log_time)
            self._last = (stamp, message.log_time)
        elif topic == topics.DIAGNOSTICS:
            try:
                msg = deserialize_message(message.data, DiagnosticArray)
            except RuntimeError:  # rclpy's RMWError: a message we cannot read does not count
                return
            for status in msg.status:
                if status.name != 'lower_body_sim':
                    continue
                self._values = {kv.key: kv.value for kv in status.values}
                self._values['clock_mode'] = status.message
                try:
                    if int(self._values.get('realtime_steps_recent', 0)) >= 100:
                        self._windows.append(float(self._values['missed_steps_recent_percent']))
                except (KeyError, ValueError):
                    pass

    def result(self) -> RunTiming | None:
        if self._first is None:
            return None
        return RunTiming(len(self._stamps), (self._last[0] - self._first[0]) * 1e-9,
                         (self._last[1] - self._first[1]) * 1e-9, self._values, self._windows)


def read_joint_states(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Every distinct ``/joint_states`` step of a recording: (t [s], q, q̇, names).

    Steps the sim re-sent (same stamp) appear once; rows are in time order.
    """
    from sensor_msgs.msg import JointState

    rows, names = {}, []
    for _schema, _channel, message in iter_messages(path, [topics.JOINT_STATES]):
        msg = deserialize_message(message.data, JointState)
        t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        rows[t] = (list(msg.position), list(msg.velocity))
        names = list(msg.name)
    stamps = sorted(rows)
    q = np.array([rows[t][0] for t in stamps])
    v = np.array([rows[t][1] for t in stamps])
    return np.array(stamps) * 1e-9, q, v, names


@dataclass(frozen=True)
class JointMetrics:
    """Tracking figures of one joint in one run."""

    joint: str
    final_error_rad: float
    rms_error_rad: float
    max_error_rad: float
    peak_torque_nm: float
    peak_current_a: float
    saturation_time_s: float


def joint_metrics(joint: str, s: JointSeries, t_end_s: float) -> JointMetrics:
    """Final error at ``t_end_s`` (the trajectory's end), RMS and max over [0, t_end]."""
    window = s.t_s <= t_end_s + 1e-9
    k_end = int(np.argmin(np.abs(s.t_s - t_end_s)))
    e = s.error_rad[window]
    dt = float(np.median(np.diff(s.t_s))) if len(s.t_s) > 1 else 0.0
    return JointMetrics(joint, abs(float(s.error_rad[k_end])), float(np.sqrt(np.mean(e ** 2))),
                        float(np.max(np.abs(e))), float(np.max(np.abs(s.effort_nm))),
                        float(np.max(np.abs(s.current_a))), float(np.sum(s.saturated) * dt))


def metrics(rec: Recording) -> list[JointMetrics]:
    """Metrics of every joint of a recording, in the run's joint order."""
    t_end = float(rec.run.get('duration_s', 5.0))
    order = rec.run.get('joints') or sorted(rec.joints)
    return [joint_metrics(j, rec.joints[j], t_end) for j in order if j in rec.joints]


# --- writing ---------------------------------------------------------------------------------

def _table(runs: dict[str, Recording]) -> str:
    lines = ['| joint | paper no. | mode | final error (end of task) [rad] | '
             'paper final error [rad] | RMS error [rad] | max error [rad] | '
             'peak torque [N·m] | peak current [A] | saturated [s] |', '|' + ' --- |' * 10]
    for mode, rec in runs.items():
        for m in metrics(rec):
            n = paper_number(m.joint)
            lines.append(f'| {m.joint} | {n} | {mode} | {m.final_error_rad:.2e} | '
                         f'{_paper_cell(n) if _is_paper(rec) else "–"} | '
                         f'{m.rms_error_rad:.2e} | '
                         f'{m.max_error_rad:.2e} | {m.peak_torque_nm:.1f} | '
                         f'{m.peak_current_a:.2f} | {m.saturation_time_s:.3f} |')
    return '\n'.join(lines)


def _paper_cell(n: int) -> str:
    """The paper's final error of joint ``n`` as the table shows it; joint 1 has no figure,
    only 'achieves 0.7875 rad without any oscillation' (recorded as 0.0)."""
    paper = PAPER_REPORTED_FINAL_ERROR_RAD.get(n)
    if paper is None:
        return '–'
    return 'reached (no figure)' if n == 1 and paper == 0.0 else f'{paper}'


def _is_paper(rec: Recording) -> bool:
    return rec.run.get('task', 'paper') == 'paper'


def write_plots(runs: dict[str, Recording], out: Path) -> list[Path]:
    """The paper's Figures 12-17 (desired vs actual), tracking errors and torques."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    first = next(iter(runs.values()))
    joints = [j for j in (first.run.get('joints') or sorted(first.joints)) if j in first.joints]
    files = []
    for name, title, ylabel in (('positions', 'Desired vs actual joint position '
                                 '(paper Figs. 12-17)', 'position [rad]'),
                                ('errors', 'Tracking error e = q_d − q', 'error [rad]'),
                                ('torques', 'Commanded link torque', 'torque [N·m]')):
        fig, axes = plt.subplots(len(joints), 1, figsize=(9, 2.2 * len(joints)), sharex=True,
                                 squeeze=False)
        for ax, joint in zip(axes[:, 0], joints):
            for k, (mode, rec) in enumerate(runs.items()):
                s = rec.joints[joint]
                if name == 'positions':
                    if k == 0:
                        ax.plot(s.t_s, s.desired_rad, 'k--', lw=1.2, label='desired')
                    ax.plot(s.t_s, s.position_rad, lw=1.0, label=f'actual ({mode})')
                elif name == 'errors':
                    ax.plot(s.t_s, s.error_rad, lw=1.0, label=mode)
                    ax.set_yscale('symlog', linthresh=1e-5)
                else:
                    ax.plot(s.t_s, s.effort_nm, lw=1.0, label=mode)
            ax.set_ylabel(ylabel, fontsize=8)
            ax.set_title(f'joint {paper_number(joint)}: {joint}', fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc='best')
        axes[-1, 0].set_xlabel('time [s]')
        fig.suptitle(title)
        fig.tight_layout()
        path = out / f'{name}.png'
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    return files


def _comparison(runs: dict[str, Recording]) -> str:
    """ppd/ctc RMS ratio per joint (n/a where a joint did not move in either)."""
    if not ('ppd' in runs and 'ctc' in runs):
        return ''
    ppd = {m.joint: m.rms_error_rad for m in metrics(runs['ppd'])}
    ctc = {m.joint: m.rms_error_rad for m in metrics(runs['ctc'])}
    cells = []
    for joint, e_ppd in ppd.items():
        e_ctc = ctc.get(joint, 0.0)
        ratio = 'n/a' if e_ppd == 0.0 or e_ctc == 0.0 else f'{e_ppd / e_ctc:.1f}×'
        cells.append(f'{joint}: {ratio}')
    return '## ctc vs ppd\n\nRMS error ratio ppd/ctc per joint: ' + ', '.join(cells) + '\n\n'


def _why_smaller(first: Recording) -> str:
    if not _is_paper(first):
        return ''
    return ("## Why our errors are so much smaller than the paper's\n\n"
            'The slaves run the gains designed from the links\' structural resonance (Eq. 36-38, '
            '`make analysis`): ω_n = 0.5·ω_res = 57-158 rad/s, Kp = 3.3e3-2.5e4 1/s², '
            'critically damped. The paper\'s Table 1 has ω_n ≈ 8 rad/s (Kp ≈ 65-72) and '
            'ζ ≈ 2. The PPD error under the coupling torque it ignores is d/((m + η²I_a)·Kp) '
            '(Eq. 17-19), so Kp alone makes it 50-400× smaller; ctc removes most of d.\n\n')


def encoder_count_rad(joint: str) -> float:
    """One count of ``joint``'s motor encoder seen at the link, 2π / (counts · η) [rad]."""
    a = load_actuators()[joint]
    return 2.0 * math.pi / (a.encoder_counts_per_rev * a.gear_ratio)


def _resolution(runs: dict[str, Recording]) -> str:
    """Which final errors are below one encoder count, the resolution they are measured at."""
    first = next(iter(runs.values()))
    joints = [m.joint for m in metrics(first)]
    if not joints:
        return ''
    count = {j: encoder_count_rad(j) for j in joints}
    below, settled = [], []
    for mode, rec in runs.items():
        ms = metrics(rec)
        n = sum(m.final_error_rad < count[m.joint] for m in ms)
        below.append(f'{mode} {n} of {len(ms)}')
        settled += [f'{mode} {m.joint}' for m in ms
                    if m.final_error_rad < count[m.joint] and m.final_error_rad > m.rms_error_rad]
    why = (f' That is why a final error can exceed the RMS over the motion ({", ".join(settled)})'
           ' without the tracking being worse.' if settled else '')
    return ('## Encoder resolution\n\n'
            'One encoder count at the link, 2π/(counts·η) [rad]: '
            + ', '.join(f'{j} {count[j]:.2e}' for j in joints) + '. The sim quantises the '
            'positions it publishes to it (`quantise_encoders`, on by default) and the errors '
            'above are measured through it, so a final error below one count is at the '
            'resolution of the measurement. Final errors below one count: '
            + ', '.join(below) + '. At the end of the task the joint comes to rest, and the '
            'servo sees it only to the nearest count.' + why + '\n\n')


def _timing(runs: dict[str, Recording]) -> str:
    """The Timing section: each run's steps, sim and wall time, misses, latency."""
    rows = []
    for mode, rec in runs.items():
        t = rec.timing
        if t is None:
            continue
        v = t.sim_values
        clock = v.get('clock_mode') or rec.run.get('clock_mode', '?')
        if clock == 'realtime' and 'realtime_steps' in v:
            n, m = int(v['realtime_steps']), int(v['missed_steps'])
            missed = f'{m} of {n} ({100.0 * m / n:.2f} %)' if n else '–'
            w = t.window_miss_percent
            per_report = (f'{np.median(w):.2f} / {max(w):.2f} %' if w else '–')
        else:
            missed = per_report = '– (lockstep waits for every answer)'
        latency = ' / '.join(v.get(f'latency_{k}_us', '–') for k in ('p50', 'p99', 'max'))
        rows.append(f'| {mode} | {clock} | {t.steps} | {t.sim_s:.3f} | {t.wall_s:.2f} | '
                    f'{t.real_time_factor:.2f} | {missed} | {per_report} | {latency} |')
    if not rows:
        return ''
    return ('\n## Timing\n\nFrom each recording alone: the `/joint_states` the sim published '
            '(sim time from the first to the last, and the wall time between their recording) '
            'and its last `/diagnostics` (missed steps: those for which some slave\'s command '
            'had not arrived by the next step, counted up to that last report, which comes '
            'every 0.5 s; per report: over each report\'s window; latency: sensor → command '
            'over the newest 4096 steps at that report, in wall time: in lockstep it is how '
            'long sim time waited for the slowest slave, so it grows with the machine\'s '
            'load, while the sim\'s results do not). The steps include the settling before '
            'the task; a step re-sent while the sim waited is recorded once per sending.\n\n'
            '| run | clock | steps | sim time [s] | wall time [s] | real-time factor | '
            'missed steps | per report: median / worst | latency p50 / p99 / max [µs] |\n'
            '|---|---|---|---|---|---|---|---|---|\n' + '\n'.join(rows) + '\n')


def write_report(runs: dict[str, Recording], out: Path, extra: str = '') -> Path:
    """``report.md`` and the plots for one or more recordings (keyed by mode)."""
    out.mkdir(parents=True, exist_ok=True)
    plots = write_plots(runs, out)
    params = '\n'.join(f'- **{mode}**: `{json.dumps(rec.run, sort_keys=True)}`'
                       for mode, rec in runs.items())
    first = next(iter(runs.values()))
    task = first.run.get('task', 'paper')
    title = 'Paper experiment' if _is_paper(first) else f'Task {task!r}'
    t_end = float(first.run.get('duration_s', 5.0))
    text = f"""# {title}: tracking report

Final error: |q_d − q| at the end of the task (t = {t_end:g} s), as
the paper reports it (Section 5); RMS and max over the whole task. Errors are those each
slave servoed on (measured through its encoder). """ + ("""The paper
gives no final error for joint 1 beyond "reached without oscillation" (shown as reached).
""" if _is_paper(first) else 'The paper reports no errors for this task.\n') + f"""

{_table(runs)}

{_comparison(runs)}{_resolution(runs)}{_why_smaller(first)}
{_timing(runs)}
{extra}

## Plots

""" + '\n'.join(f'![{p.stem}]({p.name})' for p in plots) + f"""

## Run parameters

{params}
"""
    path = out / 'report.md'
    path.write_text(text)
    return path


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``lower_body_report``: report and plots from recordings."""
    p = argparse.ArgumentParser(prog='lower_body_report', description=__doc__.split('\n')[0])
    p.add_argument('recordings', nargs='+', help='MCAP files written by the recorder')
    p.add_argument('--out', default='.', help='folder for report.md and the PNGs')
    a = p.parse_args(argv)
    runs = {}
    for path in a.recordings:
        rec = read_recording(path)
        runs[rec.run.get('mode', Path(path).stem)] = rec
    print(write_report(runs, Path(a.out)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
