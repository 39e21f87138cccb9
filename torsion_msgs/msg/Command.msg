# Drive command answering one State sample.
#
# mode selects what `value` is:
#   MODE_TORQUE   torque on inertia 0, in the plant's torque units (N m or oz-in, see State.units)
#   MODE_VOLTAGE  motor terminal voltage, V (needs motor electrics)
#   MODE_DUTY     PWM duty cycle, -1 .. +1 (sign = direction); V = duty * supply voltage

uint8 MODE_TORQUE = 0
uint8 MODE_VOLTAGE = 1
uint8 MODE_DUTY = 2

std_msgs/Header header
uint64 state_index            # sample_index of the State this command answers
uint8 mode
float64 value                 # see mode for the unit
