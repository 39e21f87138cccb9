# Lofaro (2008) Appendix B: Table 1 with actuator and load damping (Eq. 64).
name: lofaro2008-damped
units: oz-in          # torque oz-in, inertia oz-in-s^2, stiffness oz-in/rad, damping oz-in-s/rad
inertias: [0.0023, 0.0033]
couplers:
  - {stiffness: 55.0, damping: 0.005}
damping: [0.072, 0.1]                 # [B_a, B_L], oz-in-s/rad
motor:
  resistance: 0.38
  inductance: 0.842e-3
  back_emf: 0.042685
  torque_constant: 6.046
  supply_voltage: 24.0
