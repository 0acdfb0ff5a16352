# State of one 3-DOF (x, y, z) Cartesian robot, one sample per control period.
# Axis order in every array is x, y, z.
std_msgs/Header header

float64[3] position        # [m] encoder position of the tool tip
float64[3] velocity        # [m/s]
float64[3] external_force  # [N] force the environment (hand, paper) applies to the robot
