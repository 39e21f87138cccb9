# The bench's main job, run 3 of 3: sliding-mode control at 10 kHz (eta 0.3, lambda 30000), thesis
# Figure 35, the analyzer on the controller's reference. A closed loop's response has no peak or dip
# for the analyzer's refinement to find, so the run measures the band's grid plus points within
# +-7 % of the plant's w_ar and w_r (the TR band).
title: lofaro2008 + sliding-mode control eta 0.3 lambda 30000 (thesis Figure 35), lockstep, dt 0.1 ms
out: bags/smc
plant:
  params: lofaro2008
  input: torque
  period_s: 0.0001
controller:
  config: smc                     # torsion_control/config/smc.yaml
sweep:
  injection: reference
  w_min_rad_s: 20.0
  w_max_rad_s: 1000.0
  points_per_decade: 20
  tr_points: [0.93, 0.965, 1.0, 1.035, 1.07]    # x w_ar and x w_r of plant.params, added to the grid
  amplitude: 0.01                 # rad
  settle_periods: 2.0
  settle_s: 0.02
  settle_tol: 0.005
  max_settle_s: 1.0
  measure_periods: 3
  refine: false
  output_limit: 100.0
