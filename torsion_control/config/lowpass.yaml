# PD + 4th-order Butterworth low-pass (thesis App. E, with velocity feedback kd = 0.05).
# The thesis' corner (w_ar + w_r)/2 = 165.27 rad/s (cutoff_w_rad_s: 0) cuts only 7.7 dB
# at w_r: with kd 0.05 the loop is then unstable at 1 ms, and with kd 0 (the thesis' P)
# too (phase margin -6.8 deg at 7.31 rad/s). This design puts the corner at 120 rad/s,
# below w_ar (18 dB at w_r). At 1 ms on lofaro2008 (torsion closed-loop --controller
# torsion_control/config/lowpass.yaml): stable, phase margin 46.6 deg at 10.3 rad/s,
# gain margin 18.5 dB at 63.5 rad/s.
lowpass_controller:
  ros__parameters:
    law: lowpass
    params: lofaro2008
    kp: 0.3                     # command units per rad
    kd: 0.05                    # command units per rad/s
    cutoff_w_rad_s: 120.0       # rad/s; 0 = (w_ar + w_r)/2 of params (165.27 rad/s for lofaro2008)
    order: 4
    mode: torque
    enabled: true
    command_limit: 0.0
    divergence_position_rad: 1000.0
    divergence_command: 0.0
    reference_lockstep: false
    status_every: 100
