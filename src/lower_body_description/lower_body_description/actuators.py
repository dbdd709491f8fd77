"""Per-joint actuator records (drive train, motor, encoder, structure), loaded and validated.

The YAML (``config/actuators.yaml``) has one mapping per joint under ``actuators:``; every
key of :class:`ActuatorParams` and :class:`StructuralData` is required. A bad file raises
:class:`~lower_body_msgs_py.errors.ConfigError` naming the file, the key and what was
expected.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class StructuralData:
    """The link's structure for the resonance bound (paper Eq. 36-38).

    The link is modelled as a cantilever of length L with a tip mass M:
    ω_o = sqrt(3 E I / (L³ M)) (Eq. 38) is its structural frequency when the actuator sees
    the effective inertia I_o; the lowest resonance is at the largest effective inertia
    I_max: ω_res = ω_o sqrt(I_o / I_max) (Eq. 36).
    """

    youngs_modulus_pa: float      # E
    area_moment_m4: float         # I (second moment of area of the link section)
    length_m: float               # L
    mass_kg: float                # M (mass carried at the tip)


@dataclass(frozen=True, slots=True)
class ActuatorParams:
    """One joint's drive train: DC motor + reduction gear + link (paper Eq. 8-24)."""

    joint: str
    gear_ratio: float                    # η (link turns once per η motor turns), η ≫ 1
    rotor_inertia_kg_m2: float           # I_a, motor side
    rotor_damping_nm_s_rad: float        # B_a, motor-bearing viscous friction, motor side
    link_damping_nm_s_rad: float         # B, link-bearing viscous friction, link side
    torque_constant_nm_a: float          # K_T
    back_emf_v_s_rad: float              # K_b
    armature_resistance_ohm: float       # R_a
    voltage_limit_v: float               # supply voltage, |e_a| ≤ this
    current_limit_a: float               # driver current limit, |i_a| ≤ this
    encoder_counts_per_rev: int          # motor-side encoder resolution
    link_inertia_nominal_kg_m2: float    # M of Eq. 20: M_ii(q) at the home posture
    link_inertia_max_kg_m2: float        # largest M_ii(q) over the joint range (Eq. 36)
    structure: StructuralData

    @property
    def peak_torque_nm(self) -> float:
        """Largest link-side torque the actuator can give: η K_T i_max."""
        return self.gear_ratio * self.torque_constant_nm_a * self.current_limit_a

    @property
    def reflected_inertia_kg_m2(self) -> float:
        """Rotor inertia seen at the link, η² I_a (Eq. 14)."""
        return self.gear_ratio ** 2 * self.rotor_inertia_kg_m2

    @property
    def reflected_damping_nm_s_rad(self) -> float:
        """Link-side damping of the drive train, B + η² B_a (Eq. 14)."""
        return self.link_damping_nm_s_rad + self.gear_ratio ** 2 * self.rotor_damping_nm_s_rad
