std_msgs/Header header
uint32 point_index            # 0-based index of the point being measured
uint32 point_count            # planned total: base grid + planned refinement points (moves only when a search ends sooner or needs more)
float64 w_rad_s               # current frequency, rad/s
string phase                  # "settling", "measuring", "refining", "done", "aborted"
float64 eta_s                 # estimated remaining simulated time, s
float64 elapsed_s             # simulated time since the sweep started, s
float64 eta_wall_s            # estimated remaining wall-clock time, s (NaN until a rate is measured)
float64 elapsed_wall_s        # wall-clock time since the sweep started, s
