"""The sim's effort-command callback in C (``_effortgate.c``) for the nominal answer.

In lockstep the sim takes N effort commands per step: read the command, count it for the
latency probe (the step's last answer takes the latency sample), keep it as the joint's
newest, file it with the barrier, then push the re-send back or, with the answer that
completes the step, step. With seven processes on two cores each such callback runs on
cold caches, several times its warm cost, on the sim's thread, the loop's critical path.
``EffortGate`` does this bookkeeping in C:

- The Python callback (``SimNode._on_command_raw`` and ``_on_command``) is the reference.
  The gate first decides, changing nothing, whether a message is that case: of the layout
  in the joint's ``CommandLayout`` (a command for this joint with one effort, which the
  Python path keeps up to date, ``command_layout.py``), one finite effort, a stamp that
  is not negative, and (in lockstep) this joint's first answer to the open step. Then it
  makes the changes the Python path makes, in its order, on the same typed state (the
  ``ProbeRing``, the ``StepBarrier``; the newest-command arrays as held buffers), and for
  the completing answer calls ``SimNode._advance_barrier``: the step itself (physics, the
  next ``/joint_states``) and every watchdog stay Python's, or the C step's.
- Everything else goes to the Python callback untouched: a new or malformed layout, a
  rejected command, an answer for another step or a second one (the barrier counts
  those). In real time only the probe and the newest-command arrays are written, as in
  Python.

The gate holds the node's ``_latest`` and ``_latest_stamp`` for its life: the node writes
them in place and never rebinds them. ``test_effort_gate.py`` feeds a sim with the gate and
one without the same random and boundary messages and compares their state after each
one. ``LOWER_BODY_ACCELERATION=python`` turns it off (with every other compiled part);
where the extension was not built the sim takes every command in Python.
"""
from __future__ import annotations

import inspect

from lower_body_sim import loop_state

try:
    from lower_body_sim import _effortgate
except ImportError:  # not built (no compiler): Python takes every command
    _effortgate = None
if loop_state._simloop is None:  # nothing to work on
    _effortgate = None
if _effortgate is not None:
    _effortgate.bind(*loop_state.types())

    class _EffortGate(_effortgate.EffortGate):
        """The C type with a signature: rclpy inspects a callback's to decide whether it
        takes the message info too (this one takes the message only)."""

        __signature__ = inspect.signature(lambda raw: None)


def available() -> bool:
    """The gate is built and the process runs compiled (``loop_state``)."""
    return _effortgate is not None and loop_state.compiled()


def in_c(callback) -> bool:
    """``callback`` is the C gate (not its Python fallback)."""
    return _effortgate is not None and isinstance(callback, _effortgate.EffortGate)


def make_effort_gate(node, joint: str, fallback):
    """The C callback of ``joint``'s effort commands for ``node`` (a ``SimNode``), handing
    every other case to ``fallback`` (bytes -> None); ``fallback`` itself where the gate is
    not available (or the node's state is of the Python twins)."""
    if not available() or not in_c_state(node):
        return fallback
    lockstep = node.clock_mode == 'lockstep'
    return _EffortGate(node.command_layouts[joint], node.joint_names.index(joint), fallback,
                       node._latest, node._latest_stamp, node.probe.ring,
                       node.barrier if lockstep else None, node._advance_barrier,
                       node.resend.progressed, node.counter)


def in_c_state(node) -> bool:
    """``node``'s loop state is of the compiled twins (the C parts work on those only)."""
    sl = loop_state._simloop
    return (isinstance(node.barrier, sl.StepBarrier) and isinstance(node.probe.ring, sl.ProbeRing)
            and isinstance(node.counter, sl.StepCounter)
            and all(isinstance(x, sl.CommandLayout) for x in node.command_layouts.values()))
