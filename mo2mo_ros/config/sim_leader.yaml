# ros2 run mo2mo_ros sim_robot --ros-args -r __ns:=/leader --params-file config/sim_leader.yaml
/**/leader/sim_robot:
  ros__parameters:
    role: leader
    sync_mode: lockstep          # lockstep | realtime
    lockstep_inputs: [command, hand]   # wait for the controller and the operator each period
    publish_clock: false         # the follower publishes /clock
    command_timeout: 0.05        # [s] stale command -> zero force (realtime mode)
    republish_period: 0.02       # [s] lockstep: re-announce an unanswered state this often
    stall_timeout: 1.0           # [s] lockstep: warn when not advanced for this long
    start_paused: false          # true: wait for ~/pause false (or ~/step) before the first period
    max_hand_force: 50.0         # [N] per axis: hand force sensor range (ceiling 100); a reading beyond it is a fault (zero force, warned)
    max_step_periods: 100000     # ~/step refuses more periods than this
    home: [0.145, 0.055, 0.02]   # [m] x, y, z of the brush tip at reset
    # Sensors as on hardware: the published state is what encoders and force sensor read
    ideal_sensors: false         # true: publish the simulator's ground truth instead
    encoder_resolution: 1.0e-6   # [m] linear encoder count (0.0: no quantisation)
    encoder_noise: 2.0e-7        # [m] rms white noise added before quantisation
    force_noise: 0.02            # [N] rms white noise on each force component
    sensor_seed: 1               # noise seed (follower: 2), so runs repeat exactly
    # TF and the robot description (robot_description: the installed urdf/brush_robot.urdf, latched)
    base_position: [0.0, 0.3, 0.0]    # [m] where it stands: world -> leader/base_link on /tf_static (beside the follower)
    world_frame: world           # parent of <namespace>/base_link
    description_prefixed: true   # robot_description's links named <namespace>/<link>, as the TF frames (false: the file as installed)
    tf_divisor: 10               # the moving joints on /tf every 10th state (100 Hz at 1 ms), its stamp
    use_sim_time: false
