# The robot loop's one period, read by every node of the loop (sims, controller; robot_loop):
#   motion_copy_system and robot_loop read it for each node; one process per node takes it as
#   its first --params-file:  ros2 run mo2mo_ros sim_robot --ros-args \
#     --params-file config/control_period.yaml --params-file config/sim_leader.yaml -r __ns:=/leader
/**:
  ros__parameters:
    control_period: 0.001        # [s] a whole number of 100 us physics steps (paper: 100 us)
