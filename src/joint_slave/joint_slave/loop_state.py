"""What a slave's servo loop remembers between messages, in one object.

Every tick reads and writes it: the Python tick (``SlaveNode``) and, where it is built,
the compiled tick (``fast_tick``, ``_fasttick.c``). So that it lives in one place, the
node, its servo and the compiled tick all use the same object: this class in a process
that runs pure Python, its compiled twin ``_fasttick.LoopState`` (the same fields, typed)
otherwise. This class is the reference the twin is tested against.
"""
from __future__ import annotations

from joint_slave.setpoints import SetpointBuffer
from lower_body_control.servo import ServoFlags
from lower_body_msgs_py.rates import MAX_SETPOINT_LEAD_S, MAX_STAMP_JUMP_S

#: The stamp checks of a slave's inputs, in ns (rates.py says why these bounds).
MAX_STAMP_JUMP_NS = round(MAX_STAMP_JUMP_S * 1e9)
MAX_SETPOINT_LEAD_NS = round(MAX_SETPOINT_LEAD_S * 1e9)


class LoopState(ServoFlags):
    """A slave's loop state; also the :class:`~lower_body_control.servo.ServoFlags` of its
    servo (energised, latched, latch_reason, hold_position, brake_position)."""

    __slots__ = (
        'setpoints',           # SetpointBuffer: the set-points kept
        'lockstep',            # the clock mode: answer every sim step once
        'last_stamp',          # the step ticked last [ns]; -1 before the first
        'last_command',        # its effort command's bytes (re-sent when the sim asks again)
        'sensor_lost',         # no /joint_states for the sensor timeout: brake latched
        'master_lost',         # the master's liveliness lapsed (or it left): hold, then brake
        'state_readers',       # readers of the servo-state topic (the state is sent only then)
        'woken_by_setpoints',  # the set-point reader wakes the executor (a lockstep wait)
        'waiting_since',       # time.monotonic() a lockstep tick began waiting for a set-point
        'last_reading_wall',   # time.monotonic() of the newest /joint_states
        'ticks',               # servo ticks taken
        'saturated_ticks',     # of those, with the motor at its current or voltage limit
        'tick_in_c',           # the compiled tick took the last tick (its reading is kept there)
    )

    def __init__(self, setpoints: SetpointBuffer, lockstep: bool, now: float):
        super().__init__()
        self.setpoints = setpoints
        self.lockstep = lockstep
        self.last_stamp = -1
        self.last_command: bytes | None = None
        self.sensor_lost = False
        self.master_lost = False
        self.state_readers = 0
        self.woken_by_setpoints = True
        self.waiting_since: float | None = None
        self.last_reading_wall = now
        self.ticks = 0
        self.saturated_ticks = 0
        self.tick_in_c = False
