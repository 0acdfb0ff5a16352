# Per-axis statistics of a translated motion channel.
string axis        # x, y, z, fx, fy or fz
float64 input_min
float64 input_max
float64 output_min
float64 output_max
float64 dtw_to_input  # DTW distance between output and input on this axis, at the model rate, within a band of one model window
