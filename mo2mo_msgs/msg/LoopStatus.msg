# State of the lockstep control loop, latched (transient local) on bilateral_controller's ~/status.
# ready: every robot the controller drives has advanced ready_periods periods through its answers,
# and nothing is stalled. Wait on ready == true before sending goals (the "graph ready" condition).
builtin_interfaces/Time stamp   # sim time of the last period answered
bool ready
string mode                     # idle | bilateral | motion_copy
string waiting_for              # what the loop waits for while stalled or starting, '' otherwise
string message                  # human-readable summary
