# The bench's main job, run 2 of 3: digital resonance equalization (torsion.laws.re_digital: the
# continuous RE's closed-loop poles matched at the loop's own 0.1 ms period; the continuous law
# itself is stable sampled only at ~2 us), thesis Figure 30. Its equalized th_a/v_in falls
# monotonically (-20 dB/dec): no extremum for the refinement to find, so the grid carries the 40+ points.
title: lofaro2008 + digital resonance equalization (thesis Figure 30), lockstep, dt 0.1 ms
out: bags/re
plant:
  params: lofaro2008
  input: voltage
  period_s: 0.0001
controller:
  config: re_digital              # torsion_control/config/re_digital.yaml
sweep:
  injection: reference
  w_min_rad_s: 20.0
  w_max_rad_s: 1000.0
  points_per_decade: 24
  amplitude: 0.01                 # rad
  settle_periods: 2.0
  settle_s: 0.05
  measure_periods: 3
  refine: true
  output_limit: 100.0
