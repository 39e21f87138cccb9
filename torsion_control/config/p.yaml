# P position control on the actuator angle (thesis App. D/E gain 0.3; the
# root-locus case of Eq. 36 is mode: voltage with kp 10 (stable) or 50 (unstable)).
# Keys: torsion.laws.config (LAW_KEYS['p'] and NODE_KEYS).
/**:
  ros__parameters:
    law: p
    params: lofaro2008          # drive parameter set (defaults written as 0 come from it)
    kp: 0.3                     # command units per rad (oz-in/rad for torque, V/rad for voltage)
    kd: 0.0                     # command units per rad/s (PD); 0 = P
    mode: torque                # torque | voltage
    enabled: true
    command_limit: 0.0          # |command| clip, command units; 0 = none
    divergence_position_rad: 1000.0   # fault to zero command beyond this |position|, rad
    divergence_command: 0.0     # fault beyond this unclipped |command|; 0 = off
    reference_lockstep: false
    status_every: 100
