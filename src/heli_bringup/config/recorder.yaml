# recorder for launch_rig runs: only what differs from the code's defaults (SPECS in recorder_node.py;
# output and planned_duration are set by launch_rig on the command line).
/**:
  ros__parameters:
    flush_period: 0.5        # wall s: at most this much is lost if the recorder is killed (chunk close + fsync + health record)
