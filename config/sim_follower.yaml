# ros2 run mo2mo_ros sim_robot --ros-args -r __ns:=/follower --params-file config/sim_follower.yaml
/follower/sim_robot:
  ros__parameters:
    role: follower
    sync_mode: lockstep
    control_period: 0.001
    lockstep_inputs: [command]
    publish_clock: true          # in lockstep the simulation is the clock
    command_timeout: 0.05
    home: [0.145, 0.055, 0.02]
    paper_stiffness: 1000.0      # [N/m] brush bristles + paper; modelled and tested 300..10000
    paper_damping: 10.0          # [N s/m]
    paper_friction: 0.3          # brush-on-paper sliding friction
    use_sim_time: false
