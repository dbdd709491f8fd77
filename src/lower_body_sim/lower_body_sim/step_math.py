"""The sim step's small-vector arithmetic in C (``_stepmath.c``), where it was built.

The rotor shaping's terms and torques, the torque limit, the joint readings and the
encoder quantisation: a few microseconds of arithmetic each, which numpy's dispatch made
tens on the sim's cold caches, on the loop's serial path (issue 6). The numpy code in
``physics.py`` and ``sensor.py`` is the reference and the fallback; ``test_physics.py``
and ``test_sensor.py`` compare the two.
"""
from __future__ import annotations

import os

try:  # built by setup.py where a compiler is (optional)
    from . import _stepmath
except ImportError:
    _stepmath = None

#: Environment variable: ``0`` keeps the arithmetic in numpy where ``_stepmath`` was built
#: (for comparison).
ENV = 'LOWER_BODY_STEP_MATH_IN_C'


def c_module():
    """``_stepmath``, or None where it was not built or ``LOWER_BODY_STEP_MATH_IN_C=0``."""
    return _stepmath if os.environ.get(ENV, '1') != '0' else None
