"""The walk on the ground's configurations, how one is run, and the targets of W2.

- ``w1``: the paper's robot (ten slaves) on the planarizer (``base: planarized``);
- ``w2``: the ``ankle_roll`` robot (twelve slaves), free in 3-D (``base: floating``), the
  CoM swaying over the stance foot (the master's defaults for that robot);
- ``w2-turn``: ``w2`` with a sudden turn: 45° of heading over six steps (three gait
  periods) from step 5, by the hip yaws, then the walk goes on.

Every figure is the sim's ground truth (:mod:`lower_body_bringup.ground_truth`), which no
controller reads. Used by ``make demo-walk`` / ``make demo-turn``
(:mod:`lower_body_bringup.demo_ground_walk`) and ``test/e2e/test_ground_walk_w2.py``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

from lower_body_bringup.ground_truth import GroundTruthLog, WalkMetrics, heading_change
from lower_body_bringup.inprocess import run_inprocess
from lower_body_bringup.stack import StackSpec

CONFIGS = ('w1', 'w2', 'w2-turn')
#: Generous wall-clock leases: a loaded machine must not read as lost slaves (lockstep
#: results do not depend on load).
LEASE = {'liveliness_lease_s': 1.0}
#: The W2 turn: the master's parameters (45° over six steps from step 5).
TURN = {'walk_turn_rad': math.radians(45.0), 'walk_turn_first_step': 5, 'walk_turn_steps': 6}
#: The gait period [s] (the paper's): the turn's window is three of them.
GAIT_PERIOD_S = 0.8


def spec(config: str, mode: str, steps: int = 20, master: dict | None = None,
         sim: dict | None = None) -> StackSpec:
    """The :class:`StackSpec` of a ground walk of ``config`` in ``mode``; ``master`` and
    ``sim`` add parameters (a turn's, ``max_steps``)."""
    if config not in CONFIGS:
        raise ValueError(f'config must be one of {CONFIGS}, got {config!r}')
    free = config != 'w1'
    masters = {'walk_steps': steps, **LEASE, **(TURN if config == 'w2-turn' else {}),
               **(master or {})}
    return StackSpec(legs='both', mode=mode, task='ground_walk',
                     base='floating' if free else 'planarized',
                     robot='ankle_roll' if free else 'paper',
                     extra={'master': masters, 'slave': LEASE, 'sim': {**LEASE, **(sim or {})}})


def run(stack: StackSpec, timeout_s: float = 600.0) -> tuple[GroundTruthLog, object, float]:
    """Run ``stack`` in this process: its ground truth, the master (destroyed; its counters
    readable), the wall time [s]."""
    logs = {}
    t0 = time.monotonic()
    nodes = run_inprocess(stack, timeout_s, started=lambda _c, nodes: logs.setdefault(
        'log', GroundTruthLog.attach(nodes['lower_body_sim'])))
    return logs['log'], nodes['master'], time.monotonic() - t0


def turn_start_s(task) -> float | None:
    """The sim time [s] the turn's first swing lifts off (the pattern's clock shifts
    applied), or None for a walk without a turn."""
    p = task.pattern.plan.params
    if not p.turn_rad:
        return None
    tau = task.pattern.plan.swings[p.turn_first_step - 1].lift_off_s
    t = tau
    for _ in range(5):  # t − δ(t) = τ: a fixed point, δ changes slowly
        t = tau + task.delay(t)[0]
    return t


@dataclass(frozen=True)
class Check:
    """One figure against its target."""

    figure: str
    value: str
    target: str
    met: bool


def w2_checks(m: WalkMetrics, log: GroundTruthLog, task, steps: int = 20) -> list[Check]:
    """W2's figures against the targets: ``steps`` steps without a fall, 1.5 m, slip under
    1 cm per step, the ZMP inside the support polygon; with a turn, 30° within three gait
    periods of its start and ten more steps after those three periods."""
    out = [
        Check('steps without falling', f'{m.steps}' + (f' (fell: {m.fall_reason})'
                                                       if m.fell else ''),
              f'>= {steps}', m.steps >= steps and not m.fell),
        Check('forward distance [m]', f'{m.distance_m:.3f}', '>= 1.5', m.distance_m >= 1.5),
        Check('max slip per stance [mm]', f'{m.max_slip_m * 1e3:.2f}', '< 10',
              m.max_slip_m < 0.01),
        Check('smallest ZMP margin in the support polygon [mm]',
              f'{m.zmp_margin_m * 1e3:.2f}', 'inside (>= -2: a rocking sole\'s edge)',
              m.zmp_margin_m >= -0.002),
    ]
    start = turn_start_s(task)
    if start is None:
        return out
    window = 3 * GAIT_PERIOD_S
    turned = math.degrees(heading_change(log, start, start + window))
    after = sum(1 for ts in m.touchdowns_s.values() for t in ts if t > start + window)
    out[1] = Check('path length [m] (the turn bends the path)', f'{m.path_m:.3f}', '>= 1.5',
                   m.path_m >= 1.5)
    out += [Check('heading change within three gait periods of the turn [deg]',
                  f'{turned:.1f}', '>= 30', turned >= 30.0),
            Check('steps after those three periods, without falling', f'{after}', '>= 10',
                  after >= 10 and not m.fell)]
    return out
