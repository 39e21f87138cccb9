# P + 4th-order Butterworth low-pass, corner (w_ar + w_r)/2 (thesis App. E).
/**:
  ros__parameters:
    law: lowpass
    params: lofaro2008
    kp: 0.3                     # command units per rad
    kd: 0.0                     # command units per rad/s
    cutoff_w_rad_s: 0.0         # rad/s; 0 = (w_ar + w_r)/2 of params (165.27 rad/s for lofaro2008)
    order: 4
    mode: torque
    enabled: true
    command_limit: 0.0
    divergence_position_rad: 1000.0
    divergence_command: 0.0
    reference_lockstep: false
    status_every: 100
