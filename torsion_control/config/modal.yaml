# Whalley & Ebrahimi modal output feedback, torque command:
#   T = input_gain (r - H th) - drive_damping th_1'
# design: true computes H, input_gain, drive_damping from gamma and decay_1_s on params.
modal_controller:
  ros__parameters:
    law: modal
    params: whalley2000
    design: true
    gamma: [-1.0, -3.0]         # 1/s^2, gamma_j = -w_n,j^2
    decay_1_s: 0.5              # 1/s
    H: [2.0, 1.0]               # per rad (design: false)
    input_gain: 100.0           # N m per rad (design: false)
    drive_damping: 0.0          # N m s/rad (design: false)
    enabled: true
    command_limit: 0.0
    divergence_position_rad: 1000.0
    divergence_command: 0.0
    reference_lockstep: false
    status_every: 100
