# ros2 run mo2mo_ros sim_robot --ros-args -r __ns:=/leader --params-file config/sim_leader.yaml
/leader/sim_robot:
  ros__parameters:
    role: leader
    sync_mode: lockstep          # lockstep | realtime
    control_period: 0.001        # [s] a whole multiple of the 100 us physics step
    lockstep_inputs: [command, hand]   # wait for the controller and the operator each period
    publish_clock: false         # the follower publishes /clock
    command_timeout: 0.05        # [s] stale command -> zero force (realtime mode)
    home: [0.145, 0.055, 0.02]   # [m] x, y, z of the brush tip at reset
    use_sim_time: false
