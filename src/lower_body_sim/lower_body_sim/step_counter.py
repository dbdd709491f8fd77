"""The sim's step number: one owner, which the node and the nominal step in C advance."""
from __future__ import annotations

from lower_body_sim.loop_state import twin


class StepCounter:
    """The current step and its sim time; the reference of ``_simloop.StepCounter``."""

    __slots__ = ('step', '_dt_ns')

    def __init__(self, dt_ns: int):
        if dt_ns <= 0:
            raise ValueError('StepCounter: dt_ns > 0')
        self._dt_ns = int(dt_ns)
        self.step = 0

    @property
    def dt_ns(self) -> int:
        return self._dt_ns

    @property
    def stamp_ns(self) -> int:
        """Sim time of the current step [ns]."""
        return self.step * self._dt_ns

    def advance(self) -> None:
        """One step on."""
        self.step += 1


def make_step_counter(dt_ns: int):
    """The process's twin (``loop_state``)."""
    return twin(StepCounter, 'StepCounter')(dt_ns)
