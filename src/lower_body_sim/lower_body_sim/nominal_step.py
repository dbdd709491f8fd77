"""The sim's nominal step in C (``_nominalstep.c``): physics, reading and publish in one call.

At every lockstep step the sim limits and shapes the commands, steps pybullet, reads it,
quantises the encoders, lays out and publishes ``/joint_states`` and prepares the next
step's shaping: ~25 Python calls and ~20 numpy calls on five- and ten-element arrays, on
the loop's critical path, on cold caches. ``NominalStep`` does that case in C:

- The Python path (``SimNode._advance``, ``PybulletLowerBody.step``,
  ``SimNode._publish_state``, ``Sensor.read``, ``JointStateWriter.serialize``) is the
  reference. The C step first decides, changing nothing, whether a step is that case:
  finite commands, nothing braked, not the run's last step (``max_steps``), the rotor
  shaping on and prepared, no sensor noise. Then it makes the changes the Python path
  makes, in its order, on the same typed state (the ``StepCounter``, the
  ``StepBarrier``, the ``ProbeRing``, the physics' ``BodyCache``) and arrays (held as
  buffers); pybullet, the publish, ``prepare`` and the tail (the task-rate copy and
  ``/clock``, ``SimNode._publish_tail``) are called through the callables handed to it
  here.
- Any other step returns False and Python takes it: a brake, the last step, noise, another
  layout, a bad command (which Python rejects).

What it is handed is fixed for its life: the arrays (the node's, the physics', the
sensor's: their owners write them in place), the physics' cache (retired, and so never
current, if the driven joints change), the constants (``max_steps``, the periods, the
message's template and offsets). ``test_nominal_step.py`` steps a sim with it and one
without through the same answers and compares their state and every published message
after each step. It is switched with the effort gate (``LOWER_BODY_ACCELERATION=python``
turns both off); where the extension was not built the sim steps in Python.
"""
from __future__ import annotations

from lower_body_sim import effort_gate, loop_state

try:
    from lower_body_sim import _nominalstep
except ImportError:  # not built (no compiler): Python steps
    _nominalstep = None
if loop_state._simloop is None:  # nothing to work on
    _nominalstep = None
if _nominalstep is not None:
    _nominalstep.bind(*loop_state.types())


def available() -> bool:
    """Built, and not turned off with the effort gate."""
    return _nominalstep is not None and effort_gate.available()


def make_nominal_step(node):
    """``node``'s (a ``SimNode``) C step, efforts -> bool (False: not taken, step in Python);
    None where it is not available."""
    if not available() or not effort_gate.in_c_state(node):
        return None
    ph, sensor, writer = node.physics, node.sensor, node._states_cdr
    if not isinstance(ph.cache, loop_state._simloop.BodyCache):
        return None
    p = ph._p
    model = sensor.model
    quiet = model.position_noise_rad == 0.0 and model.velocity_noise_rad_s == 0.0
    at_q, at_v, at_e = writer.value_offsets
    n = len(node.applied)
    if tuple(writer.lengths) != (n, n, n):
        return None
    arrays = (node.braked, node._brake_at, node.applied, node._true_q, node._true_v,
              ph._driven, ph._neg_peak_nm, ph.peak_torque_nm, sensor._quantised,
              sensor._steps)
    scalars = (node.max_steps, node.task_state_period if node.pub_task_states is not None
               else 0, node.clock_period_steps, ph.rotor_model and ph._c is not None, quiet)
    layout = (writer._template, writer._stamp_at, at_q, at_v, at_e)
    calls = (p.setJointMotorControlArray, (ph._body, ph._d_bullet, p.TORQUE_CONTROL),
             p.stepSimulation, p.getJointStates, (ph._body, ph._index), ph._client,
             node._publish_states, node._publish_tail, ph.prepare, node.resend.progressed)
    return _nominalstep.NominalStep(node.counter, node.barrier, node.probe.ring, ph.cache,
                                    arrays, scalars, layout, calls)
