# Actuator force command for one 3-DOF Cartesian robot, one per control period.
# In lockstep simulation header.stamp must equal the stamp of the state it answers.
std_msgs/Header header

float64[3] force  # [N] actuator force along x, y, z
