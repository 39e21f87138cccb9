# Identification with the controller in place (docs/fit.md, "Closed-loop identification"), low band:
# the rig emulator standing in for the unknown rig (torsion_rig_driver/config/unknown_rig.yaml) behind
# the rig driver, under P (p_unknown_rig.yaml), swept at the controller's reference; the bands and
# periods of the open-loop walkthrough (low.yaml, high.yaml). Then
#   torsion fit out/rig/clid_low out/rig/clid_high --controller runs/rig/p_unknown_rig.yaml \
#       --structure two-inertia --input duty --motor lofaro2008 --drive-pole --delay --out out/rig/clid_fit
# identifies the plant as (Y/R)/(U/R). The reference amplitude (rad) puts about 0.05 duty into the
# command above the loop's crossover (u/r -> kp there), as the open-loop bands inject.
title: rig (emulated unknown_rig) under P, swept at the reference, 20..110 rad/s, for torsion fit
out: out/rig/clid_low
max_wall_s: 600
plant:
  kind: emulator
  params: ../../torsion_rig_driver/config/unknown_rig.yaml
  period_s: 0.007                 # the driver's minimum cycle (the thesis' 142 Hz)
  encoder_baud: 38400             # raised (the AD4-B takes it; power-up 9600): the host's serial time per cycle
  drive_baud: 115200              # shrinks, and with it the sample-time scatter (p90 7.7 ms against 9.3 ms at 9600/38400)
  driver: {command_timeout_s: 1.0}
controller:
  config: p_unknown_rig.yaml      # (relative to this file)
sweep:
  injection: reference
  w_min_rad_s: 20.0
  w_max_rad_s: 110.0
  points_per_decade: 20
  amplitude: 3.0                  # rad at the reference: ~0.05 duty of command
  settle_s: 0.5
  settle_periods: 2.0
  measure_periods: 6
  params: ../../torsion_rig_driver/config/unknown_rig.yaml
