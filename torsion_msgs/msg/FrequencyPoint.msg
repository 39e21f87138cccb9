# One measured frequency-response point.
std_msgs/Header header
uint32 point_index
float64 w_rad_s               # rad/s
float64 gain_db               # dB, 20 log10 |output/input|
float64 phase_deg             # deg, unwrapped along the sweep
float64 amplitude             # excitation amplitude used (unit of the injection point)
uint32 periods                # integer number of periods integrated
float64 settle_s              # settling time spent before integrating, s
float64 quality_db            # fundamental-to-residual ratio of the output, dB
float64 coherence             # 0..1
float64 thd                   # total harmonic distortion of the output, ratio (2nd..5th harmonics)
string input_signal           # e.g. "command", "reference"
string output_signal          # e.g. "position[0]"
