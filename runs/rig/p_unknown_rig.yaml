# The controller of the closed-loop identification runs (runs/rig/clid_low.yaml, clid_high.yaml;
# docs/fit.md): P on the actuator angle, in duty, weak as the analyzer's open-loop weak loop (its kp at
# 30 rad/s for this set, fr.gains_for): predicted at dt 0.007 s on the set, phase margin 77 deg at
# 8.2 rad/s, gain margin 21 dB at 61 rad/s (torsion closed-loop --controller THIS --dt-s 0.007, with
# params an absolute path). A stiffer P (the kp 0.0586 of torsion design notch --mode duty, 29 rad/s
# crossover) rang at 25-40 rad/s after every host stall, and that wander wrecked the points above w_ar.
# No notch: a notch at w_r would take the command's content at w_r out (u/r -> 0), and with it what
# the fit needs there.
p_controller:
  ros__parameters:
    law: p
    params: ../../torsion_rig_driver/config/unknown_rig.yaml
    kp: 0.015                     # duty per rad
    kd: 0.0
    mode: duty
    command_limit: 0.5            # duty
