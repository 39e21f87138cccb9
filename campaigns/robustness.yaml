# How each remedy holds up when J_L, K_c and B_c are only known to +-20 %: all six laws, each
# designed on the nominal lofaro2008 plant (defaults written as 0, e.g. the notch centre, come
# from the nominal set), each run on 100 plants drawn uniformly within +-20 % of J_L, K_c, B_c,
# for two values of one gain: 200 members per law.
#   torsion campaign campaigns/robustness.yaml --out out/robustness
# Linear laws: exact sampled-loop figures (a P member: ~0.12 s); SMC is nonlinear and is
# stepped-sine swept sample by sample at 1e-4 s on the compiled sample loop (docs/kernel.md): 74
# measured points, each settling up to 15 s: ~1 s a member (median 0.99 s, at most 2.1 s), plus
# a one-time compile of ~4 s per machine (cached on disk). The whole campaign, 1,200 members on
# 2 local workers: 165 s (2 min 51 s wall with start-up), measured on an idle 2-core machine
# (load 0.4-2); interpreted, one SMC member took 165 s of CPU.
campaign: robustness
seed: 2008
params: lofaro2008
samples: 100
parameters:
  inertias[1]:           {distribution: uniform, low: -20, high: 20, unit: "%"}   # J_L
  couplers[0].stiffness: {distribution: uniform, low: -20, high: 20, unit: "%"}   # K_c
  couplers[0].damping:   {distribution: uniform, low: -20, high: 20, unit: "%"}   # B_c
laws:
  - law: p
    dt_s: 1.0e-3
    gains: {kp: 0.3, kd: [0.003, 0.01]}          # oz-in/rad, oz-in-s/rad
  - law: notch
    dt_s: 1.0e-3
    gains: {kp: 0.3, kd: [0.003, 0.01]}
  - law: lowpass
    dt_s: 1.0e-3
    gains: {kp: 0.3, kd: [0.003, 0.01]}
  - law: re
    dt_s: 2.0e-6
    gains: {current_gain: [-0.2, -0.1]}          # V/A (thesis -0.2)
  - law: smc
    dt_s: 1.0e-4
    gains: {eta: 0.3, lam: [30000.0, 10000.0]}   # rad/s^2, 1/s (thesis 0.3, 30000)
  - law: modal
    dt_s: 1.0e-3
    gains: {gamma: [-100.0, -40000.0], decay_1_s: [2.0, 5.0]}   # 1/s^2, 1/s
figures:
  method: auto
  open_loop: analytic
  points: 25
  step: {amplitude_rad: 0.1, duration_s: 1.0, max_duration_s: 30.0}
maps: {x: "inertias[1]", y: "couplers[0].stiffness", metric: tr_mag_change_db}
