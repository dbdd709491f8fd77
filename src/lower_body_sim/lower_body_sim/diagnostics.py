"""What the sim reports on ``/diagnostics``."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lower_body_msgs_py.conversions import time_msg


def realtime_window(steps: int, missed: int, window_from: tuple[int, int]) -> dict[str, object]:
    """Real time: the steps, and those missed, in all and since ``window_from`` (the
    counts at the last report): ``missed_steps_recent`` of ``realtime_steps_recent`` had
    some driven joint's command late, so a reader gets the current rate, not one diluted
    by, or dominated by, the start-up."""
    steps0, missed0 = window_from
    recent = steps - steps0
    return {'realtime_steps': steps, 'missed_steps': missed,
            'realtime_steps_recent': recent, 'missed_steps_recent': missed - missed0,
            'missed_steps_recent_percent':
                f'{100.0 * (missed - missed0) / recent:.2f}' if recent else 'nan'}


def sim_values(sim, realtime: dict[str, object]) -> dict[str, object]:
    """The key/values of ``sim`` (a ``SimNode``), with ``realtime``'s."""
    return {'step': sim.step, 'sim_time_s': f'{sim.stamp_ns * 1e-9:.3f}',
            'lost_slaves': ','.join(sorted(sim.lost)),
            'deadline_misses': sim.deadline_misses, **realtime,
            'rejected_commands': sim.rejected,
            'ignored_answers': sim.barrier.ignored, 'resent_steps': sim.resend.resent,
            'waiting_for': ','.join(sim.barrier.missing),
            'braked_joints': ','.join(j for j, b in zip(sim.joint_names, sim.braked) if b),
            'answers_in_receive_thread': sum(r.counts['called']
                                             for r in sim.receive_thread_ticks),
            **sim.probe.values(), **sim.senders.values()}


def diagnostic_array(values: dict[str, object], error: bool, mode: str,
                     stamp_ns: int) -> DiagnosticArray:
    """One status of the sim (ERROR while a slave is lost, or once a foreign writer sent
    commands) with ``values``."""
    status = DiagnosticStatus(level=DiagnosticStatus.ERROR if error else DiagnosticStatus.OK,
                              name='lower_body_sim', hardware_id='pybullet', message=mode,
                              values=[KeyValue(key=k, value=str(x)) for k, x in values.items()])
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = time_msg(stamp_ns)
    return arr
