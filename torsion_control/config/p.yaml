# PD position control on the actuator angle: the thesis' P gain 0.3 (App. D/E) plus
# velocity feedback kd = 0.05, which the free two-inertia plant needs: P alone has no
# phase margin on its double integrator, and sampled at 1 ms it is unstable (phase
# margin -0.21 deg at 7.31 rad/s; kd: 0 reproduces it). This design, at 1 ms on
# lofaro2008 (torsion closed-loop --controller torsion_control/config/p.yaml):
# stable, phase margin 59.5 deg at 10.3 rad/s, gain margin 39.3 dB at the Nyquist
# frequency; rigid-body damping ratio kd / (2 sqrt(kp (J_a + J_L))) = 0.61.
# The root-locus case of Eq. 36 is mode: voltage, kd 0, kp 10 (stable) or 50 (unstable).
# Keys: torsion.laws.config and docs/laws.md.
p_controller:
  ros__parameters:
    law: p
    params: lofaro2008          # drive parameter set (defaults written as 0 come from it)
    kp: 0.3                     # command units per rad (oz-in/rad for torque, V/rad for voltage)
    kd: 0.05                    # command units per rad/s (PD); 0 = P
    mode: torque                # torque | voltage
    enabled: true
    command_limit: 0.0          # |command| clip, command units; 0 = none
    divergence_position_rad: 1000.0   # fault to zero command beyond this |position|, rad
    divergence_command: 0.0     # fault beyond this unclipped |command|; 0 = off
    reference_lockstep: false
    status_every: 100
