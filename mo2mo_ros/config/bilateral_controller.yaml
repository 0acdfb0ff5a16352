# ros2 run mo2mo_ros bilateral_controller --ros-args --params-file config/bilateral_controller.yaml
/**/bilateral_controller:
  ros__parameters:
    use_sim_time: true
    mode: bilateral              # idle | bilateral at start; motion copy is the ~/replay action
    sync_mode: lockstep          # lockstep: answer both robots' period k together | realtime
    robots: [leader, follower]   # the robots driven; [follower] replays without a leader
    # Paper Table I
    kp: 1200.0                   # [1/s^2] position P gain
    kd: 70.0                     # [1/s]   position D gain
    pseudo_derivative_pole: 40.0 # [rad/s] g_pd, velocity for the PD law
    force_filter_pole: 20.0      # [rad/s] g_f, RFOB low-pass
    # Not in the paper
    kf: 1.0                      # [-] force gain: common-mode acceleration = kf (f_l + f_f) / Mn
    common_mode_damping: [10.0, 10.0, 60.0]  # [1/s] keeps the force loop stable on stiff paper
    dob_pole: 200.0              # [rad/s] DOB cut-off
    observer_velocity_pole: 1000.0  # [rad/s] velocity used inside DOB / RFOB
    nominal_mass: [1.2, 0.7, 0.3]   # [kg] Mn per axis (moving mass of the gantry stack)
    viscous_friction: [3.0, 2.5, 2.0]  # [N s/m] known friction the RFOB removes
    gravity_axis_mass: 0.3       # [kg] carried against gravity on z
    # Safety
    max_force: 40.0              # [N] per-axis command saturation
    workspace_min: [-0.01, -0.01, -0.015]  # [m]
    workspace_max: [0.21, 0.21, 0.07]      # [m]
    # Bilateral: a robot whose partner's state is older than this (wall time) gets zero force until
    # the partner is heard again (> the sims' republish_period 0.02 s; costs nothing in lockstep).
    hold_timeout: 0.05           # [s]
    # No state for this many periods of wall time -> zero force, idle. 200 suits a real-time robot;
    # in lockstep a stalled state stalls physics too, so only a long gap means a dead robot.
    watchdog_periods: 5000
    stall_timeout: 1.0           # [s] wall: warn when a robot's state waits this long for the other's
    ready_periods: 10            # ~/status says ready after this many periods answered
    peer_timeout: 30.0           # [s] a replay goal waits this long for a follower state
    sync_duration: 1.0           # [s] robots that start apart are pulled together over this
    # Replay
    ease_in_duration: 1.0        # [s] from the follower's pose to the trajectory start
    ease_out_lift: 0.01          # [m] lift at the end (and on a cancel), then rest with zero force
    # A trajectory outside these is refused before it starts; while it runs, the reference is
    # slowed to replay_max_speed and the follower's force held within gravity +- replay_max_force.
    replay_max_force: 10.0       # [N] a trajectory force above this per axis is refused (writing: 1-3 N)
    replay_max_speed: 1.0        # [m/s] a replay faster than this between samples is refused
    replay_max_acceleration: 30.0  # [m/s^2] over 10 ms windows (demo: writing < 5, translation < 15)
    replay_max_duration: 600.0   # [s] a longer trajectory is refused as its bag is read
    trajectory_topic: motion/leader  # in a replayed bag; relative: this namespace's (/pair2/motion/leader)
