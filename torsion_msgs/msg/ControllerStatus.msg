# Published by every controller node: what it is doing and, on a fault, why.
uint8 STATE_DISABLED = 0
uint8 STATE_RUNNING = 1
uint8 STATE_FAULT = 2

std_msgs/Header header
string law                    # p, notch, lowpass, re, smc, modal
uint8 state
string reason                 # empty unless state == STATE_FAULT
uint64 steps                  # commands published so far
uint32 saturated              # commands clipped to the output limit
float64 last_command          # last command value, in the command's unit
float64 error                 # reference minus measurement, rad (laws with a position error)
