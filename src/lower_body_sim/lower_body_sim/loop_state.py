"""Which twin of the sim's typed loop state a process runs: the compiled one (``_simloop``)
or the pure-Python reference.

Each piece of state that the sim's nominal path in C reads or writes (the lockstep
barrier, the probe's rings, the step counter, the physics' cache, the effort commands'
layout) is one object with one API, in two implementations: a Python class, the
reference, and its compiled twin in ``_simloop``, which the C effort gate and the C step
work on directly. The node and its modules use that API whichever twin they hold.
``test_sim_state.py`` checks that the twins behave alike on random and boundary sequences.
"""
from __future__ import annotations

from lower_body_runtime import acceleration

try:
    from lower_body_sim import _simloop
except ImportError:  # not built (no compiler): the Python twins and the Python path
    _simloop = None


def compiled() -> bool:
    """The compiled twins are built and the process runs compiled (``acceleration``)."""
    return _simloop is not None and acceleration.compiled()


def types() -> tuple[type, ...]:
    """The compiled state types the C gate and the C step are bound to (their ``bind``)."""
    return (_simloop.StepBarrier, _simloop.ProbeRing, _simloop.CommandLayout,
            _simloop.StepCounter, _simloop.BodyCache)


def twin(python_class, name: str):
    """The class to build: ``_simloop.<name>`` where :func:`compiled`, else
    ``python_class``."""
    return getattr(_simloop, name) if compiled() else python_class
