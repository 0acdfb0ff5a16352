# ros2 run mo2mo_ros recorder --ros-args --params-file config/recorder.yaml
# Start/stop a labelled demonstration:  ~/start (mo2mo_msgs/srv/StartRecording), ~/stop
/**/recorder:
  ros__parameters:
    output_dir: ~/mo2mo_bags          # bags are <output_dir>/<bag_name>/ (rosbag2 folders)
    topics:                           # exact names, recorded as they appear; relative: in the recorder's namespace
      - leader/state
      - follower/state
      - leader/command
      - follower/command
      - leader/hand_wrench
      - motion/leader
      - motion/follower
      - motion/virtual_leader
      - /clock
      - /tf                           # the robots' moving joints (sim_robot, tf_divisor)
      - /tf_static                    # where each robot stands, fixed joints (latched)
      - leader/robot_description      # the URDF (latched): Foxglove's 3D panel, RViz
      - follower/robot_description
      - leader/joint_states           # sensor_msgs/JointState: what ROS tools plot (rqt_plot, PlotJuggler)
      - follower/joint_states
    topic_regex: ""                   # also record topics fully matching this (e.g. "/sim/.*")
    exclude_regex: ""                 # never record topics fully matching this
    # topics, topic_regex, exclude_regex may be set while running: they apply from the next ~/start
    # (mo2mo record start NAME --topics T... / --regex R sets them for one recording)
    start_on_launch: false            # record at once into bag_name, labels from custom_data
    bag_name: ""                      # "" = demo_<date>-<time>
    custom_data: [""]                 # "key=value" labels for start_on_launch (skill, task, trial)
    compression: none                 # none | zstd | lz4 (MCAP chunk compression)
    max_bag_duration: 0.0             # [s] split into <name>_N.mcap files; 0 = never
    max_bag_size: 0                   # [bytes] split by size; 0 = never
    flush_period: 0.5                 # [s] chunks reach the file this often: a SIGKILL loses ~this
    queue_depth: 10000                # subscription history depth: absorbs ~0.5 s of scheduling hiccups
    max_queue: 1000000                # writer queue [messages]; beyond: counted as dropped
    graph_scan_period: 0.5            # [s] discovery of new matching topics
    status_period: 5.0                # [s] progress log while recording
    disk_warn_mb: 1024                # [MB] /diagnostics WARN below this free space in output_dir
    qos_overrides_path: ""            # YAML {topic: {reliability: ..., durability: ..., depth: ...}}
    use_sim_time: false               # true: log times in /clock time, as ros2 bag record --use-sim-time
