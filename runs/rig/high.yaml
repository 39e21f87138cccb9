# The rig walkthrough (README, docs/fit.md), step 1 of 4, high band: the open loop in duty on the
# rig emulator standing in for a rig the bench does not know (torsion_rig_driver/config/unknown_rig.yaml),
# behind the rig driver; on the physical rig: kind: rig, ports: [motor, load, drive]. Many periods per
# point above w_ar, where the host's jitter costs most.
# The analyzer sweeps with timebase stamps (the rig samples at the rate it achieves) and its weak PD
# loop designed on the nominal lofaro2008 (what is known before the rig is identified).
title: rig (emulated unknown_rig) open loop th_a/duty, 110..300 rad/s
out: out/rig/high
max_wall_s: 900
plant:
  kind: emulator
  params: ../../torsion_rig_driver/config/unknown_rig.yaml
  period_s: 0.007                 # the driver's minimum cycle (the thesis' 142 Hz)
  driver: {command_timeout_s: 1.0}
sweep:
  injection: plant_input
  w_min_rad_s: 110.0
  w_max_rad_s: 300.0               # below the Nyquist of a 10 ms period the rig may achieve on a loaded host
  points_per_decade: 20
  amplitude: 0.05                 # duty
  settle_s: 0.5
  settle_periods: 2.0
  measure_periods: 40
  refine: false
  params: lofaro2008              # the weak loop's gains
  loop_w_rad_s: 30.0
  command_limit: 0.9
