# ros2 run mo2mo_ros live_view --ros-args --params-file config/live_view.yaml
# Foxglove: Open connection -> Foxglove WebSocket -> ws://127.0.0.1:8765; 3D panel /live_view/scene,
# Plot panels /live_view/<robot>.x .y .z .fz (robot: leader, follower, virtual_leader); the standard
# topics as they are: /follower/joint_states, /tf, /tf_static, /<robot>/robot_description, /diagnostics
/**/live_view:
  ros__parameters:
    host: 127.0.0.1                   # WebSocket server address ("0.0.0.0": every interface)
    port: 8765                        # WebSocket port (0: any free one, logged)
    rate: 30.0                        # [Hz] scene and plot updates (the control loop runs at 1 kHz)
    queue_depth: 100                  # messages kept per state / relayed topic between updates (BEST_EFFORT keep-last)
    frame_id: world                   # frame of the scene entities
    trail_spacing: 0.0005             # [m] one ink trail point this far from the last
    max_trail_points: 20000           # ink trail kept; beyond it the oldest goes
    arrow_scale: 0.01                 # [m/N] force arrow length
    tip_diameter: 0.006               # [m] tip spheres
