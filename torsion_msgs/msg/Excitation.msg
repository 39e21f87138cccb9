# The analyzer's injected signal at one sample (also recorded so that offline
# Bode analysis works from the raw input and output signals).
uint8 INJECT_PLANT_INPUT = 0        # open loop: added to the drive command
uint8 INJECT_REFERENCE = 1          # closed loop: added to the controller reference
uint8 INJECT_CONTROLLER_OUTPUT = 2  # loop gain / sensitivity: added after the controller

std_msgs/Header header
uint64 sample_index           # State sample this excitation is applied after
uint8 injection
uint32 point_index            # index of the frequency point in the plan
float64 w_rad_s               # excitation frequency, rad/s
float64 amplitude             # in the unit of the injection point (torque units, V, duty or rad)
float64 value                 # injected value at this sample, same unit
bool measuring                # false while settling, true over the integration window
