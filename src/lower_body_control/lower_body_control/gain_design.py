"""PD gain design from physics (paper Eq. 33-38) and an evaluation of the paper's Table 1.

The PPD servo acts on a unit-inertia system, so ``ë + K_d ė + K_p e = 0`` with
ω_n = √K_p (Eq. 33) and ζ = K_d/(2√K_p) (Eq. 34); K_p in 1/s², K_d in 1/s.

Resonance bound (Eq. 36-37): the lowest un-modelled structural resonance is at the largest
effective inertia, ``ω_res = ω_o √(I_o/I_max)``, and ``ω_n ≤ 0.5 ω_res``, i.e.
``K_p ≤ (0.5 ω_o)² I_o/I_max``. ω_o is the link's cantilever frequency √(3EI/(L³M))
(Eq. 38), taken as the structural frequency when the actuator sees its nominal effective
inertia I_o. Effective inertias are motor side, ``I_eff = I_a + M/η²`` (Eq. 20), with M the
link inertia about the joint axis at the nominal and at the most extended posture.

What the evaluation of Table 1 finds (:func:`evaluate_paper_table`): the paper states its
controllers are designed for critical damping (ζ = 1), but its gains give
ζ = K_d/(2√K_p) ≈ 1.8-2.4 at ω_n ≈ 8.1-8.5 rad/s: overdamped, never overshooting but slower
than critical (2 % settling ≈ 1.6-2.2 s instead of ≈ 0.7 s). The critically damped K_d for
those K_p would be 2√K_p ≈ 16-17 1/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from lower_body_control.second_order import overshoot, settling_time
from lower_body_description.actuators import ActuatorParams, StructuralData
from lower_body_msgs_py.errors import InvalidInputError
from lower_body_msgs_py.joints import paper_number

#: The paper's Table 1: paper joint number -> (K_p [1/s²], K_d [1/s]).
PAPER_TABLE_1: dict[int, tuple[float, float]] = {
    1: (65.0, 32.0), 2: (68.0, 30.0), 3: (72.0, 34.0), 4: (65.0, 38.0), 5: (70.0, 34.0),
}


def _positive(name: str, value: float) -> float:
    if not (math.isfinite(value) and value > 0.0):
        raise InvalidInputError(f'{name} must be finite and > 0, got {value}')
    return value


def natural_frequency(kp: float) -> float:
    """ω_n = √K_p (Eq. 33), rad/s, for K_p in 1/s²."""
    return math.sqrt(_positive('kp', kp))


def damping_ratio(kp: float, kd: float) -> float:
    """ζ = K_d/(2√K_p) (Eq. 34), dimensionless."""
    if not (math.isfinite(kd) and kd >= 0.0):
        raise InvalidInputError(f'kd must be finite and >= 0, got {kd}')
    return kd / (2.0 * math.sqrt(_positive('kp', kp)))


def gains_for(omega_n: float, zeta: float = 1.0) -> tuple[float, float]:
    """(K_p, K_d) = (ω_n², 2ζω_n) for ω_n in rad/s; the inverse of Eq. 33-34."""
    _positive('omega_n', omega_n)
    if not (math.isfinite(zeta) and zeta >= 0.0):
        raise InvalidInputError(f'zeta must be finite and >= 0, got {zeta}')
    return omega_n * omega_n, 2.0 * zeta * omega_n


def critically_damped_kd(kp: float) -> float:
    """K_d = 2√K_p (Eq. 35), 1/s: the damping gain that makes ζ = 1."""
    return 2.0 * math.sqrt(_positive('kp', kp))


def structural_frequency(s: StructuralData) -> float:
    """ω_o = √(3EI/(L³M)) (Eq. 38), rad/s: cantilever of length L with tip mass M."""
    e = _positive('youngs_modulus_pa', s.youngs_modulus_pa)
    i = _positive('area_moment_m4', s.area_moment_m4)
    length = _positive('length_m', s.length_m)
    m = _positive('mass_kg', s.mass_kg)
    return math.sqrt(3.0 * e * i / (length ** 3 * m))


def effective_inertia_actuator(params: ActuatorParams, link_inertia_kg_m2: float) -> float:
    """Motor-side effective inertia I_a + M/η² (Eq. 20), kg·m², for link inertia M."""
    eta = _positive('gear_ratio', params.gear_ratio)
    return params.rotor_inertia_kg_m2 + link_inertia_kg_m2 / (eta * eta)


def resonance_frequency(omega_o: float, i_o: float, i_max: float) -> float:
    """ω_res = ω_o √(I_o/I_max) (Eq. 36), rad/s."""
    return _positive('omega_o', omega_o) * math.sqrt(_positive('i_o', i_o)
                                                      / _positive('i_max', i_max))


def kp_resonance_bound(omega_o: float, i_o: float, i_max: float) -> float:
    """Largest K_p allowed by Eq. 37: (0.5 ω_o)² I_o/I_max, 1/s²."""
    return (0.5 * omega_o) ** 2 * i_o / i_max


@dataclass(frozen=True, slots=True)
class GainDesign:
    """One joint's designed gains and the quantities they follow from.

    omega_o, omega_res, omega_n in rad/s; i_o, i_max motor-side kg·m²; kp in 1/s²,
    kd in 1/s; settling_time_s the exact 2 % settling time of the step response.
    """

    joint: str
    omega_o: float
    i_o: float
    i_max: float
    omega_res: float
    omega_n: float
    zeta: float
    kp: float
    kd: float
    settling_time_s: float = math.nan


#: ω_n/ω_res of Eq. 37: the designed gains sit on the bound.
RESONANCE_BOUND = 0.5


def design_gains(params: ActuatorParams, zeta: float = 1.0,
                 resonance_fraction: float = RESONANCE_BOUND, *,
                 beyond_bound: bool = False) -> GainDesign:
    """Gains for one joint: ω_n = resonance_fraction·ω_res (0.5: as high as Eq. 37 allows).

    With the default fraction, K_p equals the Eq. 37 bound (0.5 ω_o)² I_o/I_max. A fraction
    above 0.5 violates Eq. 37 and is refused unless ``beyond_bound`` asks for it explicitly
    (the resonance study of ``make demo-resonance``, docs/flexible-links.md).
    """
    top = math.inf if beyond_bound else RESONANCE_BOUND
    if not (math.isfinite(resonance_fraction) and 0.0 < resonance_fraction <= top):
        raise InvalidInputError(
            f'resonance_fraction must be in (0, 0.5] (Eq. 37), got {resonance_fraction}'
            + ('' if beyond_bound else '; beyond_bound=True allows more'))
    omega_o = structural_frequency(params.structure)
    i_o = effective_inertia_actuator(params, params.link_inertia_nominal_kg_m2)
    i_max = effective_inertia_actuator(params, params.link_inertia_max_kg_m2)
    omega_res = resonance_frequency(omega_o, i_o, i_max)
    omega_n = resonance_fraction * omega_res
    kp, kd = gains_for(omega_n, zeta)
    return GainDesign(params.joint, omega_o, i_o, i_max, omega_res, omega_n, zeta, kp, kd,
                      settling_time(omega_n, zeta))


def natural_frequency_at_ratio(params: ActuatorParams, ratio: float) -> float:
    """ω_n = ratio·ω_res (rad/s) for any ratio > 0, Eq. 37's bound or not: what a slave's
    ``natural_frequency_rad_s`` parameter takes to run at ω_n/ω_res = ratio."""
    return design_gains(params, resonance_fraction=ratio, beyond_bound=True).omega_n


def link_stiffness(params: ActuatorParams) -> float:
    """k = ω_res² M_max [N·m/rad]: the joint spring of the flexible model, referred to the
    link alone, so that the link rings at the design's ω_res (Eq. 36) against a held motor at
    its largest inertia M_max (docs/flexible-links.md). The flexible sim builds its springs
    with it, and the master's sag compensation divides the gravity torque by it."""
    omega_res = design_gains(params).omega_res
    return omega_res ** 2 * params.link_inertia_max_kg_m2


def design_gain_table(actuators: dict[str, ActuatorParams], zeta: float = 1.0,
                      resonance_fraction: float = 0.5) -> list[GainDesign]:
    """:func:`design_gains` for every joint of ``actuators`` (name -> params), in its order."""
    return [design_gains(p, zeta, resonance_fraction) for p in actuators.values()]


def paper_joint_number(joint: str) -> int:
    """The paper's number (1-5) of a joint name, e.g. ``right_knee_pitch`` -> 4."""
    return paper_number(joint)


@dataclass(frozen=True, slots=True)
class PaperGainEvaluation:
    """One row of the paper's Table 1 evaluated with Eq. 33-35.

    omega_n rad/s; kp 1/s²; kd, kd_critical 1/s; settling_time_s the exact 2 % settling
    time; overshoot_free is True when the step response cannot overshoot (ζ ≥ 1).
    """

    joint_number: int
    kp: float
    kd: float
    omega_n: float
    zeta: float
    kd_critical: float
    overshoot_free: bool
    overshoot: float
    settling_time_s: float
    settling_time_critical_s: float


def evaluate_paper_table(
        table: dict[int, tuple[float, float]] | None = None) -> list[PaperGainEvaluation]:
    """Evaluate the paper's Table 1 (or ``table``): ω_n, ζ, critical K_d, overshoot, settling.

    Finding: every row has ζ ≈ 1.8-2.4 although the paper claims ζ = 1 — overdamped.
    """
    rows = []
    for number, (kp, kd) in sorted((table or PAPER_TABLE_1).items()):
        wn, zeta = natural_frequency(kp), damping_ratio(kp, kd)
        rows.append(PaperGainEvaluation(number, kp, kd, wn, zeta, critically_damped_kd(kp),
                                        zeta >= 1.0, overshoot(zeta), settling_time(wn, zeta),
                                        settling_time(wn, 1.0)))
    return rows
