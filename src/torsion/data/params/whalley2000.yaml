# Whalley & Ebrahimi (2000) two-inertia example: J1 = J2 = 100 kg m^2,
# k = 100 N m/rad, c1 = c2 = 100 N m s/rad (brake/tacho damping to ground).
name: whalley2000
units: SI             # torque N m, inertia kg m^2, stiffness N m/rad, damping N m s/rad
inertias: [100.0, 100.0]
couplers:
  - {stiffness: 100.0, damping: 0.0}
damping: [100.0, 100.0]
