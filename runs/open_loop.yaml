# The bench's main job, run 1 of 3 (scripts/bench.sh hands runs/*.yaml to `torsion sweep`):
# lofaro2008's open loop th_a/T (thesis Figure 6), the analyzer at the plant input answering each
# State (with its weak PD loop keeping the free chain from drifting), lockstep at 1 ms.
title: lofaro2008 open loop th_a/T (thesis Figure 6), lockstep, dt 1 ms
out: bags/open_loop
plant:
  params: lofaro2008
  input: torque
  period_s: 0.001
sweep:
  injection: plant_input
  w_min_rad_s: 20.0
  w_max_rad_s: 1000.0
  points_per_decade: 20
  amplitude: 0.05                 # oz-in
  settle_s: 0.4
  refine: true                    # locate w_ar and w_r
  loop_w_rad_s: 20.0
