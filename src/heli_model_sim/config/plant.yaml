# plant_node (heli_model_sim) params file: only what differs from the code's defaults (SPECS in
# plant_node.py: pacing lockstep, real_time_factor 1.0, lockstep_timeout 0.5 wall s, dt 2 ms,
# sample_period 20 ms, noise on, seed 0, model belt_cpx.yaml, ...). Load with --ros-args --params-file.
# Every parameter with its default, range and meaning: README.md "Parameters", or
# `scripts/heli-run heli_bringup param describe /heli/plant NAME` on a running node.
/**:
  ros__parameters: {}
