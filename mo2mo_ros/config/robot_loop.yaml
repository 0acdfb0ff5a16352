# ros2 run mo2mo_ros robot_loop: the composed loop's owner (nodes/robot_loop.py)
/**/robot_loop:
  ros__parameters:
    sync_mode: lockstep          # lockstep: as fast as the CPU allows | realtime: the steady clock paces it
    publish_divisor: 1           # publish every n-th period's samples (1: every sample)
    gc_periods: 100              # realtime: a young-generation gc in the slack of every n-th period
    thread_priority: 50          # realtime: SCHED_FIFO priority of the loop thread (0: normal scheduler)
