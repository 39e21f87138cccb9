# Digital resonance equalization (torsion.laws.re_digital): full state feedback on the exact ZOH
# model at the loop's period whose sampled closed loop has the continuous RE's poles
# (V = 200 v_in - 20 th_a' + 0.2 i, thesis Fig. 29 / Eq. 37) mapped to z = exp(p T)
# (python-control place), input gain matching its low-frequency velocity gain. Stable at any
# period (poles out of reach at T are placed at z = exp(-1 - j/2)); at 1e-4 s its TR figures
# are the continuous RE's. v_in = reference.position (kp = 0) or kp (r - th_a).
# Needs the motor states: measured (State.current_measured true: the simulated plant with
# input voltage or duty) or estimated from the encoder angles and the applied command by a
# Kalman current estimator (observer auto: when current_measured is false, e.g. the rig).
# The rig: mode duty, period_s its nominal cycle, delay_s its State-to-drive latency,
# drive_pole_rad_s the drive's lag (see docs/re-smc.md).
re_digital_controller:
  ros__parameters:
    law: re_digital
    params: lofaro2008
    mode: voltage               # voltage | duty
    period_s: 0.0               # s; 0 = design for each State's dt_s
    delay_s: 0.0                # s; command acts this long after its State
    observer: auto              # auto | on | off
    velocity_gain: 20.0         # V per rad/s   (the continuous RE it matches)
    current_gain: -0.2          # V per A
    input_gain: 200.0           # V per unit of v_in
    kp: 0.0                     # outer position gain; 0 = rate loop
    drive_pole_rad_s: 0.0       # rad/s; 0 = the params' drive pole, if any
    encoder_resolution_rad: [2.27e-4, 6.28e-4]   # rad per count, actuator and load (observer)
    observer_input_noise: 0.01  # command units rms per sample (observer)
    observer_torque_noise: 0.01 # torque units rms per sample (observer)
    min_damping: 0.0            # floor on the matched poles' damping ratio (0 = the continuous RE's)
    enabled: true
    command_limit: 0.0          # command units; 0 = none
    divergence_position_rad: 1000.0
    divergence_command: 0.0
    reference_lockstep: false
    status_every: 100
