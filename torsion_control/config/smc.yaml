# Sliding-mode control (thesis Eq. 38-56, eta + F), torque command, loop 1e-4 s.
smc_controller:
  ros__parameters:
    law: smc
    params: lofaro2008
    eta: 0.3                    # rad/s^2
    lam: 30000.0                # 1/s
    phi: 1.0                    # boundary layer on s, rad/s (floored per period: torsion.laws.smc)
    j_min: 0.0                  # oz-in-s^2; 0 = J_a
    j_max: 0.0                  # oz-in-s^2; 0 = J_a + J_L
    damping: -1.0               # oz-in-s/rad; < 0 = sum of params damping (0 for lofaro2008)
    enabled: true
    command_limit: 0.0
    divergence_position_rad: 1000.0
    divergence_command: 0.0
    reference_lockstep: false
    status_every: 100
