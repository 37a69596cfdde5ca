# recorder defaults for launch_rig runs (output and planned_duration are set by launch_rig on the command line).
/**:
  ros__parameters:
    flush_period: 0.5        # wall s: at most this much is lost if the recorder is killed (chunk close + fsync + health record)
    discovery_period: 0.5    # wall s
    diagnostics_period: 1.0  # wall s
    queue_depth: 5000        # keep-last per topic: the burst the writers resend after a stall of the recorder (1 s at 15x = 750)
    batch_period: 0.01       # wall s: one wake-up per batch of messages, not per message
