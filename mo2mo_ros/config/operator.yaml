# ros2 run mo2mo_ros operator --ros-args --params-file config/operator.yaml
/**/operator:
  ros__parameters:
    use_sim_time: true
    characters_file: ''          # '' = the package's config/characters.yaml
    profiles_file: ''            # '' = the package's config/operator_profiles.yaml
    origin: [0.10, 0.10]         # [m] centre of the character on the paper
    size: 0.08                   # [m] character box
    rest: [0.145, 0.055, 0.02]   # [m] every trial starts and ends here (the sims' home)
    hold_between_trials: true    # hold the leader still between writings (false: let go)
    peer_timeout: 30.0           # [s] a write goal waits this long for a leader state
