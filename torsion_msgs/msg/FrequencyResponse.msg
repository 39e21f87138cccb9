# Result of a whole sweep.
uint8 STATUS_COMPLETE = 0
uint8 STATUS_ABORTED = 1

std_msgs/Header header
uint8 status
string reason                 # why the sweep stopped early (empty when complete)
uint32 failed_point_index     # plan index of the point where it stopped (when aborted)
float64[] w_rad_s
float64[] gain_db
float64[] phase_deg
float64[] quality_db
float64 w_r_rad_s             # located resonance (NaN when not found)
float64 w_ar_rad_s            # located anti-resonance (NaN when not found)
float64 peak_to_dip_db
