# Resonance equalization (Bigley & Rizzo; thesis Fig. 29, Eq. 37), voltage command:
#   V = input_gain * v_in - velocity_gain * th_a' - current_gain * i
# v_in = reference.position (kp = 0: the rate loop's input) or kp (r - th_a).
# Needs the plant with input: voltage. With these gains the loop has a
# 7.9 krad/s, zeta 0.014 electromechanical mode: sampled it is stable only
# for dt <= ~2e-6 s (torsion closed-loop; docs/laws.md).
re_controller:
  ros__parameters:
    law: re
    params: lofaro2008
    velocity_gain: 20.0         # V per rad/s
    current_gain: -0.2          # V per A (negative: positive current feedback, R_eff = 0.18 ohm)
    input_gain: 200.0           # V per unit of v_in (reproduces Eq. 37)
    kp: 0.0                     # outer position gain; 0 = rate loop
    enabled: true
    command_limit: 0.0          # V; 0 = none
    divergence_position_rad: 1000.0
    divergence_command: 0.0
    reference_lockstep: false
    status_every: 100
