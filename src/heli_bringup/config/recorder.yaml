# recorder defaults for launch_rig runs (output is set by launch_rig on the command line).
/**:
  ros__parameters:
    flush_period: 1.0        # wall s: at most this much is lost if the recorder is killed
    discovery_period: 0.5    # wall s
    queue_depth: 2000        # buffers bursts of a lockstep run faster than real time
    batch_period: 0.01       # wall s: one wake-up per batch of messages, not per message
