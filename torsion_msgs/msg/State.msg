# Full state of the coupled drive at one sample, published by the plant node
# and by the rig driver (same topic, same meaning).
#
# Units: angles in rad, angular rates in rad/s, rad/s^2. Torque, current and
# voltage are in the unit system named by `units` (the parameter set's):
#   "SI"        torque N m, current A, voltage V
#   "oz-in"     torque oz-in (lofaro2008 sets: numbers used exactly as the thesis does), current A, voltage V
# Index 0 of each array is the actuator (motor side), the last one the load.

std_msgs/Header header        # stamp = simulated (or measured) time of this sample
uint64 sample_index           # k; a lockstep plant advances only when a Command with state_index == k arrives
float64 dt_s                  # time since the previous sample, s (the control period, or the measured one on the rig)
string units                  # unit system of torque/current/voltage, see above
float64[] position            # rad, per inertia
float64[] velocity            # rad/s, per inertia
float64[] acceleration        # rad/s^2, per inertia
float64 torque                # applied drive torque on inertia 0 over the step that ends here (torque units)
float64 motor_current         # A; NaN when the plant has no motor electrics or the rig has no current sensor
float64 motor_voltage         # V; NaN when the plant is torque-driven
bool current_measured         # true only when motor_current is a measured or simulated value, never for a fake
uint32 rejected_commands      # running count of commands rejected (non-finite, wrong index, wrong mode)
uint32 saturated_commands     # running count of commands clipped to the limits
