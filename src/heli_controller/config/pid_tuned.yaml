# Overrides of pid.yaml that meet the closed-loop criterion on the heli_model_sim plant
# (fig. 4.13 profile, every step: steady-state error < 0.5 deg). Load AFTER pid.yaml:
#   --ros-args --params-file .../pid.yaml --params-file .../pid_tuned.yaml
# Only two table 4.6 values change (README.md, "Closed loop", explains why):
/**:
  ros__parameters:
    pitch.i: 20.0   # table 4.6: 0.01 (no integral action -> P-only offset against the gravity/thrust imbalance)
    yaw.d: 10.0     # table 4.6: 50 (PID zeros at -0.2 +- 0.4j rad/s bound the slowest yaw mode: 5 % settling > 15 s)
