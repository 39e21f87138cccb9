# Controller reference (set point) with its derivatives, for laws that need them (SMC).
# In lockstep a controller with `reference_lockstep: true` answers State k only
# once it holds a Reference with sample_index >= k, so closed-loop sweeps stay
# deterministic; a free-running source may leave sample_index at 0.
std_msgs/Header header
uint64 sample_index           # first State sample this reference applies to
float64 position              # rad (actuator angle for single-output laws)
float64 velocity              # rad/s
float64 acceleration          # rad/s^2
