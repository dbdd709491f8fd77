"""Survey of the link-side inertia each actuator sees: M_ii(q) over the joint range.

``link_inertia_nominal_kg_m2`` of a joint is M_ii at the home posture q = 0 and
``link_inertia_max_kg_m2`` the largest M_ii found over the joint range (paper Eq. 20, 36):
rigid bodies only, no rotor armature. The range is covered by a three-level grid (each joint
at its lower limit, 0 and its upper limit: 3¹⁰ configurations, which holds the limit-box
corners and the straight leg) and ``samples`` uniform random configurations (fixed seed, so
the survey is reproducible).

Run ``python -m lower_body_description.inertia_survey`` to print the values for
``config/actuators.yaml`` next to what the file holds.
"""
from __future__ import annotations

import argparse
import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lower_body_description.robot_model import build_pinocchio_model, import_pinocchio
from lower_body_msgs_py.joints import PAPER, Robot, robot_named


@dataclass(frozen=True, slots=True)
class InertiaSurvey:
    """One joint's diagonal mass-matrix entry: at q = 0 and its maximum (kg·m²)."""

    nominal_kg_m2: float
    max_kg_m2: float


def survey_configurations(lower: np.ndarray, upper: np.ndarray, samples: int,
                          seed: int) -> np.ndarray:
    """q = 0, the grid {lower, 0, upper}ⁿ, then ``samples`` uniform draws (rad)."""
    levels = [sorted({lo, min(max(0.0, lo), hi), hi}) for lo, hi in zip(lower, upper, strict=True)]
    corners = np.array(list(itertools.product(*levels)), dtype=float)
    rng = np.random.default_rng(seed)
    draws = rng.uniform(lower, upper, size=(samples, lower.size))
    return np.vstack([np.zeros((1, lower.size)), corners, draws])


def survey_inertia(urdf: str | Path | None = None, samples: int = 2000,
                   seed: int = 20240601, robot: Robot = PAPER) -> dict[str, InertiaSurvey]:
    """M_ii at q = 0 and max M_ii over the joint range, per joint (kg·m², no armature)."""
    pin = import_pinocchio()
    model, data = build_pinocchio_model(urdf, robot=robot)
    configs = survey_configurations(np.asarray(model.lowerPositionLimit),
                                    np.asarray(model.upperPositionLimit), samples, seed)
    diagonals = np.array([np.diagonal(pin.crba(model, data, q)) for q in configs])
    return {name: InertiaSurvey(float(diagonals[0, i]), float(diagonals[:, i].max()))
            for i, name in enumerate(robot.all_joints)}


def main(args: list[str] | None = None) -> None:
    """Print the survey and, if the YAML loads, the values it holds."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--urdf', default=None, help='URDF (default: the package one)')
    parser.add_argument('--samples', type=int, default=2000)
    parser.add_argument('--robot', default='paper', help='paper (default) or ankle_roll')
    opts = parser.parse_args(args)
    from lower_body_description.actuators import load_actuators
    try:
        records = load_actuators()
    except Exception as exc:  # noqa: BLE001 - show the survey even if the YAML is broken
        print(f'(actuators.yaml not loaded: {exc})')
        records = {}
    print(f'{"joint":20s} {"nominal":>10s} {"max":>10s}   {"yaml nominal":>12s} {"yaml max":>10s}')
    for name, s in survey_inertia(opts.urdf, opts.samples,
                                            robot=robot_named(opts.robot)).items():
        rec = records.get(name)
        held = (f'{rec.link_inertia_nominal_kg_m2:12.5g} {rec.link_inertia_max_kg_m2:10.5g}'
                if rec else '')
        print(f'{name:20s} {s.nominal_kg_m2:10.5g} {s.max_kg_m2:10.5g}   {held}')


if __name__ == '__main__':
    main()
