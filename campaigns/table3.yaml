# Lofaro (2008) Table 3 as a campaign: resonance equalization (RE, thesis gains: velocity 20 V
# per rad/s, current -0.2 V/A, input 200; voltage plant, sampled at 2 us) on the seven load
# inertias J_L = ratio x J_a (J_a = 0.0023 oz-in-s^2), each member swept exactly as a row of
# `torsion report thesis` (torsion.figures: refined open-loop sweeps for w_ar, w_r and the
# open-loop dB separation; the closed loop r -> th_a stepped-sine swept at 25 band points plus
# 40 within +-7 % of each of w_ar and w_r). Its rows equal the report's Table 3 "measured" values.
#   torsion campaign campaigns/table3.yaml --out out/table3
campaign: table3
params: lofaro2008
parameters:
  inertias[1]:                     # J_L:J_a = 100, 10, 2, 1.435, 0.5, 0.1, 0.01
    distribution: grid
    values: [0.23, 0.023, 0.0046, 0.0033005, 0.00115, 0.00023, 0.000023]
    unit: oz-in-s^2
laws:
  - law: re
    dt_s: 2.0e-6
figures:
  method: swept
  open_loop: swept
  points: 25
