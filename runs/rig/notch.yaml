# The rig walkthrough, step 4 of 4: the closed loop of the notch designed from the fit
# (torsion design notch --params out/rig/fit/fit.yaml --mode duty --dt-s 0.007 --out out/rig/notch_fit.yaml),
# swept at its reference on the emulated rig and compared with its prediction (the fitted plant:
# torsion bode out/rig/cl --model out/rig/fit/fit.yaml --law out/rig/notch_fit.yaml).
title: rig (emulated unknown_rig) + P + notch from the fit, closed loop th_a/r
out: out/rig/cl
max_wall_s: 900
plant:
  kind: emulator
  params: ../../torsion_rig_driver/config/unknown_rig.yaml
  period_s: 0.007
  driver: {command_timeout_s: 1.0}
controller:
  config: out/rig/notch_fit.yaml  # (relative to the working directory)
sweep:
  injection: reference
  w_min_rad_s: 10.0
  w_max_rad_s: 300.0
  points_per_decade: 20
  amplitude: 0.05                 # rad
  settle_s: 1.0
  settle_periods: 2.0
  measure_periods: 4
  params: lofaro2008
