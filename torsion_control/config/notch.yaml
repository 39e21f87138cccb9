# PD + notch at w_r, +-4 % (thesis App. D, with the velocity feedback kd = 0.05 that
# the sampled loop needs: with kd: 0 it is unstable at 1 ms, phase margin -0.38 deg at
# 7.31 rad/s). notch_width is the pole damping ratio, the -3 dB band is w0 (1 -+ 0.04);
# Tustin prewarped at w0 per period. At 1 ms on lofaro2008 (torsion closed-loop
# --controller torsion_control/config/notch.yaml): stable, phase margin 59.2 deg at
# 10.3 rad/s, gain margin 39.3 dB at the Nyquist frequency; its TR mode keeps a damping
# ratio of only 0.0048 (the notch takes the controller out at w_r).
notch_controller:
  ros__parameters:
    law: notch
    params: lofaro2008
    kp: 0.3                     # command units per rad
    kd: 0.05                    # command units per rad/s
    notch_w_rad_s: 0.0          # rad/s; 0 = w_r of params (201.44 rad/s for lofaro2008)
    notch_width: 0.04           # pole damping ratio (half-width of the -3 dB band, fraction of w0)
    notch_depth: 0.0            # zero damping ratio; 0 = infinite notch
    mode: torque
    enabled: true
    command_limit: 0.0
    divergence_position_rad: 1000.0
    divergence_command: 0.0
    reference_lockstep: false
    status_every: 100
