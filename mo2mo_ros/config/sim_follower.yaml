# ros2 run mo2mo_ros sim_robot --ros-args -r __ns:=/follower --params-file config/sim_follower.yaml
/**/follower/sim_robot:
  ros__parameters:
    role: follower
    sync_mode: lockstep
    lockstep_inputs: [command]
    publish_clock: true          # in lockstep the simulation is the clock
    command_timeout: 0.05
    republish_period: 0.02
    stall_timeout: 1.0
    start_paused: false
    max_hand_force: 50.0         # [N] per axis: hand force sensor range (ceiling 100); a reading beyond it is a fault (zero force, warned)
    max_step_periods: 100000     # ~/step refuses more periods than this
    home: [0.145, 0.055, 0.02]
    paper_stiffness: 1000.0      # [N/m] brush bristles + paper; modelled and tested 300..10000
    paper_damping: 10.0          # [N s/m]
    paper_friction: 0.3          # brush-on-paper sliding friction
    ideal_sensors: false         # true: publish the simulator's ground truth instead
    encoder_resolution: 1.0e-6   # [m]
    encoder_noise: 2.0e-7        # [m]
    force_noise: 0.02            # [N]
    sensor_seed: 2               # independent of the leader's (1)
    # TF and the robot description (robot_description: the installed urdf/brush_robot.urdf, latched)
    base_position: [0.0, 0.0, 0.0]    # [m] where it stands: world -> follower/base_link on /tf_static
    world_frame: world           # parent of <namespace>/base_link
    description_prefixed: true   # robot_description's links named <namespace>/<link>, as the TF frames (false: the file as installed)
    tf_divisor: 10               # the moving joints on /tf every 10th state (100 Hz at 1 ms), its stamp
    use_sim_time: false
