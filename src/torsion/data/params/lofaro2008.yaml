# Lofaro (2008) thesis, Table 1 (mechanics) and Table 2 (DC motor).
# The thesis uses these numbers as one coherent unit system even where its
# tables print other labels (oz/in, oz-in/krpm, N-m/A); docs/model.md.
name: lofaro2008
units: oz-in          # torque oz-in, inertia oz-in-s^2, stiffness oz-in/rad, damping oz-in-s/rad
inertias: [0.0023, 0.0033]            # [J_a, J_L], oz-in-s^2 (actuator first)
couplers:
  - {stiffness: 55.0, damping: 0.005}  # K_c oz-in/rad, B_c oz-in-s/rad
damping: [0.0, 0.0]                   # [B_a, B_L] to ground, oz-in-s/rad
motor:
  resistance: 0.38        # R_a, ohm
  inductance: 0.842e-3    # L, H
  back_emf: 0.042685      # K_e, V-s/rad
  torque_constant: 6.046  # K_t, oz-in/A (as the thesis uses it)
  supply_voltage: 24.0    # V, duty-cycle input: V = duty * supply (assumed; not in the thesis)
