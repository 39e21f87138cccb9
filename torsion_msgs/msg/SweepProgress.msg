std_msgs/Header header
uint32 point_index            # 0-based index of the point being measured
uint32 point_count            # points planned so far (refinement may add some)
float64 w_rad_s               # current frequency, rad/s
string phase                  # "settling", "measuring", "refining", "done", "aborted"
float64 eta_s                 # estimated remaining simulated time, s
float64 elapsed_s             # simulated time since the sweep started, s
