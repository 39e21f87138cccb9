# Controller reference (set point) with its derivatives, for laws that need them (SMC).
std_msgs/Header header
float64 position              # rad (actuator angle for single-output laws)
float64 velocity              # rad/s
float64 acceleration          # rad/s^2
