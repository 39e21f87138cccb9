# The rig walkthrough, step 4 for the tuned design: the PD + notch that torsion tune chose for the
# worst case over plants drawn from the fit's covariance
# (torsion tune notch --fit out/rig/fit/fit.json --samples 30 --mode duty --dt-s 0.007 --tradeoff none --out out/rig/tune),
# swept at its reference on the emulated rig and compared with its prediction on the fitted plant
# (torsion bode out/rig/cl_tuned --model out/rig/fit/fit.yaml --law out/rig/tune/notch_tuned.yaml).
# The amplitude is 10x the P + notch run's: above its bandwidth the tuned loop's th_a is ~30 dB down,
# and 0.05 rad of reference would move the load by less than an encoder count.
title: rig (emulated unknown_rig) + the notch tuned over the fit's uncertainty, closed loop th_a/r
out: out/rig/cl_tuned
max_wall_s: 900
plant:
  kind: emulator
  params: ../../torsion_rig_driver/config/unknown_rig.yaml
  period_s: 0.007
  driver: {command_timeout_s: 1.0}
controller:
  config: out/rig/tune/notch_tuned.yaml   # (relative to the working directory)
sweep:
  injection: reference
  w_min_rad_s: 10.0
  w_max_rad_s: 300.0
  points_per_decade: 20
  amplitude: 0.5                  # rad
  settle_s: 1.0
  settle_periods: 2.0
  measure_periods: 4
  params: lofaro2008
