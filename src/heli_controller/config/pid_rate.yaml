# The PID's D term on the measured body rates (derivative_on: rate, README "PID"): D = -Kd x the
# axis' FLU body rate (p, q, r; rad/s) instead of the difference of the estimated attitude. Load
# AFTER pid.yaml (+ pid_tuned.yaml or a tuned gains file) and at start (the node subscribes to the
# rates then):  --ros-args --params-file .../pid.yaml --params-file .../pid_tuned.yaml --params-file .../pid_rate.yaml
# The tuner takes it as a fixed setting: tune --controller pid --params pid.yaml pid_tuned.yaml pid_rate.yaml
/**:
  ros__parameters:
    roll.derivative_on: rate
    pitch.derivative_on: rate
    yaw.derivative_on: rate
