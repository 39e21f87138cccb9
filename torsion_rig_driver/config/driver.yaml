# Parameters of the rig_driver node (torsion_rig_driver/driver.py); units in the names.
# The physical rig (thesis Appendix F): two US Digital AD4-B-S readers, MicroMo MVP 2001 A01.
rig_driver:
  ros__parameters:
    motor_port: /dev/ttyUSB0      # motor-side AD4-B (1024 CPR on the armature, before the gearbox)
    load_port: /dev/ttyUSB1       # load-side AD4-B (2500 CPR on the load shaft)
    drive_port: /dev/ttyUSB2      # MVP 2001
    encoder_baud: 9600            # AD4-B power-up baud
    drive_baud: 38400             # MVP DIP switch setting
    node: 1                       # MVP node address
    motor_cpr: 1024
    load_cpr: 2500
    gear_ratio: 6.75              # motor encoder turns per actuator (gearbox output) turn
    byte3: ignore                 # AD4 position byte 3: ignore | sign_extend
    checksum: false               # MVP CK 1 mode
    reply_timeout_s: 0.0          # 0 = 3 x wire time + 20 ms
    command_timeout_s: 0.1        # watchdog, s
    duty_limit: 1.0               # |duty| cap (also sent to the drive as SM)
    supply_voltage: 24.0          # V at 100 % duty (thesis: motor command scaled to +-24 V)
    velocity_window: 5            # samples in the quadratic velocity/acceleration fit
    max_speed_rad_s: 1000.0       # plausibility bound on each shaft, rad/s (24 V no-load: 562)
    period_s: 0.0                 # 0 = as fast as the links allow
    status_every_s: 0.1           # drive ST poll period, s
    backoff_initial_s: 0.05
    backoff_max_s: 2.0
    lost_after_timeouts: 5
    rt_priority: 0                # SCHED_FIFO priority of the serial threads (0 = normal)
    units: oz-in
    diagnostics_period_s: 1.0
