# A rig the bench does not know, for the rig walkthrough (README, docs/fit.md): the emulator runs
# this set (scripts/rig.sh --emulator-params torsion_rig_driver/config/unknown_rig.yaml) and
# torsion fit has to find it from a sweep. The motor electrics are lofaro2008's (what the motor's
# data sheet says, and what the fit is given with --motor lofaro2008); the mechanics, the damping
# to ground and the drive lag are not: a stiffer coupler, a heavier load, a bearing and a brake.
name: unknown_rig
units: oz-in                          # torque oz-in, inertia oz-in-s^2, stiffness oz-in/rad, damping oz-in-s/rad
inertias: [0.0023, 0.0041]            # [J_a, J_L], oz-in-s^2
couplers:
  - {stiffness: 62.0, damping: 0.008} # K_c oz-in/rad, B_c oz-in-s/rad
damping: [0.004, 0.012]               # [B_a, B_L] to ground, oz-in-s/rad
motor:
  resistance: 0.38
  inductance: 0.842e-3
  back_emf: 0.042685
  torque_constant: 6.046
  supply_voltage: 24.0
  drive_pole_rad_s: 70.0              # the drive's first-order lag, rad/s (the thesis found ~70 on its rig)
