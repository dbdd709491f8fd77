# Per-joint actuator records of the lower body (lower_body_description.actuators).
# Every key is required; the joint name is the mapping key. SI units throughout
# (link side unless the key says motor side). Loaded by load_actuators(), which rejects a
# missing/extra key, a wrong type or an out-of-range value with the file, key and expectation.
#
# Sources
# * Motors: maxon EC 45 flat, brushless, 48 V windings, maxon catalogue data sheets
#   ("EC 45 flat Ø43.5 mm, brushless, 70 Watt" and "... 50 Watt", values at nominal voltage):
#     70 W, 48 V: line 10 terminal resistance 3.07 Ω, line 12 torque constant 80.8 mNm/A,
#                 line 13 speed constant 118 rpm/V, line 16 rotor inertia 181 gcm²,
#                 line 3 no-load current 135 mA at line 2 no-load speed 5580 rpm,
#                 line 8 stall current 16 A.
#     50 W, 48 V: line 10 3.61 Ω, line 12 78.6 mNm/A, line 13 121 rpm/V, line 16 135 gcm²,
#                 line 3 104 mA at line 2 5740 rpm, line 8 stall current 13 A.
#   K_b = 60 / (2π · speed constant) V·s/rad, equal to K_T in SI as it must be.
#   B_a (motor-side viscous friction) = K_T · no-load current / no-load speed, i.e. the whole
#   no-load friction torque taken as viscous: 70 W 1.87e-5, 50 W 1.36e-5 N·m·s/rad.
# * Gears: Harmonic Drive CSF strain-wave component sets, standard ratios 100 / 120 / 160
#   (η ≫ 1, back-drivable only through η² I_a: reflected inertia 0.135-0.463 kg·m²).
# * B (link side): output bearing and gear viscous friction, an engineering estimate
#   (0.1 N·m·s/rad) to be identified on the real joint.
# * Drivers: 48 V supply; current limit 8-10 A, below the motors' stall currents (13 / 16 A)
#   and within the 15 A peak of a maxon ESCON 50/5 class servo controller. The peak link
#   torque η K_T i_max (60-105 N·m) covers gravity (< 15 N·m on the gantry) and the paper's
#   experiment with a wide margin and leaves room for a supported walking gait; it is also the
#   URDF effort limit (tested).
# * Encoder: 1024-CPT incremental encoder on the motor, quadrature decoded: 4096 counts/rev.
# * link_inertia_nominal/max: python -m lower_body_description.inertia_survey (Pinocchio M_ii
#   at q = 0 and its maximum over the joint range, rigid bodies only; tested to 1 %).
# * structure (paper Eq. 38, ω_o = sqrt(3 E I / (L³ M))): aluminium (E = 70 GPa) links as
#   cantilevers with the distal mass at the tip. Area moment of a tube
#   I = π (D⁴ - d⁴) / 64, of a plate I = b h³ / 12:
#     hip joints: thigh tube D 30 mm, wall 2 mm: I = 1.733e-8 m⁴, L 0.294 m,
#                 M = shank + foot 2.135 kg -> ω_o = 259 rad/s
#     knee:       shank tube D 22 mm, wall 2 mm: I = 6.346e-9 m⁴, L 0.2952 m,
#                 M = foot 0.5075 kg -> ω_o = 319 rad/s
#     ankle:      foot sole plate 66 x 4 mm: I = 3.52e-10 m⁴, L (ankle to toe) 0.1312 m,
#                 M = foot 0.5075 kg -> ω_o = 254 rad/s
#     ankle roll: the shank tube bent sideways (its reaction): I = 6.346e-9 m⁴, L 0.2952 m,
#                 M = foot + the roll housing 1.1075 kg -> ω_o = 216 rad/s
#
# The ankle roll (robot `ankle_roll` only, urdf/lower_body_ankle_roll.urdf; the paper robot
# ignores these two records): the ankle pitch's drive (EC 45 flat 50 W, CSF ratio 100, 8 A:
# the same peak link torque, 62.88 N·m), its link inertias from
# `python -m lower_body_description.inertia_survey --robot ankle_roll`. On that robot the
# paper's joints keep their records above (the same drives); their survey figures there are
# larger (the two 0.6-kg roll housings at the ankles: hip pitch M_ii max 0.806 against 0.597,
# knee 0.153 against 0.100 kg·m²), see docs/walking.md.

actuators:

  right_hip_yaw:                          # peak link torque η K_T i_max = 62.880 N·m
    gear_ratio: 100                       # Harmonic Drive CSF, ratio 100
    rotor_inertia_kg_m2: 1.35e-05         # EC 45 flat 50 W, line 16
    rotor_damping_nm_s_rad: 1.36e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0786          # line 12
    back_emf_v_s_rad: 0.0789              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.61         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 8.0                  # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.0092269 # inertia_survey: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.59816       # inertia_survey: max M_ii(q)
    structure:                            # thigh tube 30 x 2 mm, tip mass = shank + foot
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 1.7329e-08
      length_m: 0.294
      mass_kg: 2.135

  right_hip_roll:                         # peak link torque η K_T i_max = 103.424 N·m
    gear_ratio: 160                       # Harmonic Drive CSF, ratio 160
    rotor_inertia_kg_m2: 1.81e-05         # EC 45 flat 70 W, line 16
    rotor_damping_nm_s_rad: 1.87e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0808          # line 12
    back_emf_v_s_rad: 0.0809              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.07         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 8.0                  # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.58202   # inertia_survey: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.59745       # inertia_survey: max M_ii(q)
    structure:                            # thigh tube 30 x 2 mm, tip mass = shank + foot
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 1.7329e-08
      length_m: 0.294
      mass_kg: 2.135

  right_hip_pitch:                        # peak link torque η K_T i_max = 96.960 N·m
    gear_ratio: 120                       # Harmonic Drive CSF, ratio 120
    rotor_inertia_kg_m2: 1.81e-05         # EC 45 flat 70 W, line 16
    rotor_damping_nm_s_rad: 1.87e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0808          # line 12
    back_emf_v_s_rad: 0.0809              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.07         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 10.0                 # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.58357   # inertia_survey: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.59727       # inertia_survey: max M_ii(q)
    structure:                            # thigh tube 30 x 2 mm, tip mass = shank + foot
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 1.7329e-08
      length_m: 0.294
      mass_kg: 2.135

  right_knee_pitch:                       # peak link torque η K_T i_max = 96.960 N·m
    gear_ratio: 120                       # Harmonic Drive CSF, ratio 120
    rotor_inertia_kg_m2: 1.81e-05         # EC 45 flat 70 W, line 16
    rotor_damping_nm_s_rad: 1.87e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0808          # line 12
    back_emf_v_s_rad: 0.0809              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.07         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 10.0                 # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.093352  # inertia_survey: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.10021       # inertia_survey: max M_ii(q)
    structure:                            # shank tube 22 x 2 mm, tip mass = foot
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 6.3460e-09
      length_m: 0.2952
      mass_kg: 0.5075

  right_ankle_pitch:                      # peak link torque η K_T i_max = 62.880 N·m
    gear_ratio: 100                       # Harmonic Drive CSF, ratio 100
    rotor_inertia_kg_m2: 1.35e-05         # EC 45 flat 50 W, line 16
    rotor_damping_nm_s_rad: 1.36e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0786          # line 12
    back_emf_v_s_rad: 0.0789              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.61         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 8.0                  # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.0025895 # inertia_survey: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.0025895     # inertia_survey: max M_ii(q)
    structure:                            # foot sole plate 66 x 4 mm, tip mass = foot
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 3.5200e-10
      length_m: 0.1312
      mass_kg: 0.5075

  left_hip_yaw:                           # peak link torque η K_T i_max = 62.880 N·m
    gear_ratio: 100                       # Harmonic Drive CSF, ratio 100
    rotor_inertia_kg_m2: 1.35e-05         # EC 45 flat 50 W, line 16
    rotor_damping_nm_s_rad: 1.36e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0786          # line 12
    back_emf_v_s_rad: 0.0789              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.61         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 8.0                  # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.0092269 # inertia_survey: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.59816       # inertia_survey: max M_ii(q)
    structure:                            # thigh tube 30 x 2 mm, tip mass = shank + foot
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 1.7329e-08
      length_m: 0.294
      mass_kg: 2.135

  left_hip_roll:                          # peak link torque η K_T i_max = 103.424 N·m
    gear_ratio: 160                       # Harmonic Drive CSF, ratio 160
    rotor_inertia_kg_m2: 1.81e-05         # EC 45 flat 70 W, line 16
    rotor_damping_nm_s_rad: 1.87e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0808          # line 12
    back_emf_v_s_rad: 0.0809              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.07         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 8.0                  # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.58202   # inertia_survey: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.59745       # inertia_survey: max M_ii(q)
    structure:                            # thigh tube 30 x 2 mm, tip mass = shank + foot
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 1.7329e-08
      length_m: 0.294
      mass_kg: 2.135

  left_hip_pitch:                         # peak link torque η K_T i_max = 96.960 N·m
    gear_ratio: 120                       # Harmonic Drive CSF, ratio 120
    rotor_inertia_kg_m2: 1.81e-05         # EC 45 flat 70 W, line 16
    rotor_damping_nm_s_rad: 1.87e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0808          # line 12
    back_emf_v_s_rad: 0.0809              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.07         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 10.0                 # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.58357   # inertia_survey: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.59727       # inertia_survey: max M_ii(q)
    structure:                            # thigh tube 30 x 2 mm, tip mass = shank + foot
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 1.7329e-08
      length_m: 0.294
      mass_kg: 2.135

  left_knee_pitch:                        # peak link torque η K_T i_max = 96.960 N·m
    gear_ratio: 120                       # Harmonic Drive CSF, ratio 120
    rotor_inertia_kg_m2: 1.81e-05         # EC 45 flat 70 W, line 16
    rotor_damping_nm_s_rad: 1.87e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0808          # line 12
    back_emf_v_s_rad: 0.0809              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.07         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 10.0                 # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.093352  # inertia_survey: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.10021       # inertia_survey: max M_ii(q)
    structure:                            # shank tube 22 x 2 mm, tip mass = foot
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 6.3460e-09
      length_m: 0.2952
      mass_kg: 0.5075

  left_ankle_pitch:                       # peak link torque η K_T i_max = 62.880 N·m
    gear_ratio: 100                       # Harmonic Drive CSF, ratio 100
    rotor_inertia_kg_m2: 1.35e-05         # EC 45 flat 50 W, line 16
    rotor_damping_nm_s_rad: 1.36e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0786          # line 12
    back_emf_v_s_rad: 0.0789              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.61         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 8.0                  # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.0025895 # inertia_survey: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.0025895     # inertia_survey: max M_ii(q)
    structure:                            # foot sole plate 66 x 4 mm, tip mass = foot
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 3.5200e-10
      length_m: 0.1312
      mass_kg: 0.5075

  right_ankle_roll:                      # peak link torque η K_T i_max = 62.880 N·m
    gear_ratio: 100                       # Harmonic Drive CSF, ratio 100
    rotor_inertia_kg_m2: 1.35e-05         # EC 45 flat 50 W, line 16
    rotor_damping_nm_s_rad: 1.36e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0786          # line 12
    back_emf_v_s_rad: 0.0789              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.61         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 8.0                  # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.00055474 # inertia_survey --robot ankle_roll: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.00055474    # inertia_survey --robot ankle_roll: max M_ii(q)
    structure:                            # shank tube 22 x 2 mm bent sideways, tip mass = foot + housing
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 6.3460e-09
      length_m: 0.2952
      mass_kg: 1.1075

  left_ankle_roll:                       # peak link torque η K_T i_max = 62.880 N·m
    gear_ratio: 100                       # Harmonic Drive CSF, ratio 100
    rotor_inertia_kg_m2: 1.35e-05         # EC 45 flat 50 W, line 16
    rotor_damping_nm_s_rad: 1.36e-05      # K_T · no-load current / no-load speed
    link_damping_nm_s_rad: 0.1            # estimate (see header)
    torque_constant_nm_a: 0.0786          # line 12
    back_emf_v_s_rad: 0.0789              # 60 / (2π · line 13)
    armature_resistance_ohm: 3.61         # line 10
    voltage_limit_v: 48.0                 # supply
    current_limit_a: 8.0                  # driver limit
    encoder_counts_per_rev: 4096          # 1024 CPT x 4
    link_inertia_nominal_kg_m2: 0.00055474 # inertia_survey --robot ankle_roll: M_ii(q = 0)
    link_inertia_max_kg_m2: 0.00055474    # inertia_survey --robot ankle_roll: max M_ii(q)
    structure:                            # shank tube 22 x 2 mm bent sideways, tip mass = foot + housing
      youngs_modulus_pa: 70.0e+9          # aluminium
      area_moment_m4: 6.3460e-09
      length_m: 0.2952
      mass_kg: 1.1075
