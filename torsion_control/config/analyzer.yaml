# Frequency-response analyzer: lofaro2008 open loop, th_a/T (thesis Figure 6).
# Units are in the names: rad/s, s; amplitude in the injection point's unit
# (here torque, oz-in, since lofaro2008 uses the thesis' oz-in system).
analyzer:
  ros__parameters:
    injection: plant_input        # plant_input | reference | controller_output
    excitation: stepped           # stepped (stepped sine) | chirp (the fast survey, docs/analyzer.md)
    chirp_resolution_rad_s: 2.0   # chirp: bin spacing (one sweep lasts 2 pi / this s)
    chirp_settle_sweeps: 1        # chirp: sweeps to periodic steady state
    chirp_sweeps: 2               # chirp: measured sweeps (>= 2, for the coherence)
    input: torque                 # torque | voltage | duty
    control_period_s: 0.001
    timebase: samples             # samples (lockstep plant) | stamps (the rig: measured sample times)
    dt_factor: 2.0                # stamps: median sample time within this factor of control_period_s
    output: "position[0]"         # th_a
    w_min_rad_s: 20.0
    w_max_rad_s: 1000.0
    points_per_decade: 20.0
    amplitude: 0.05               # oz-in
    settle_periods: 4.0
    settle_s: 0.5
    settle_tol: 0.001
    measure_periods: 4
    refine: true
    refine_tol: 0.001             # locate w_r, w_ar to 0.1 %
    params: lofaro2008
    loop_w_rad_s: 20.0            # weak PD loop: rigid-body poles near 20 rad/s (see torsion.fr.loop)
    loop_zeta: 1.0
    progress_every_s: 10.0        # log a progress line at least this often (wall s) within a long point
