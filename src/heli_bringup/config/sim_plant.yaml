# plant_node in the fig. 4.13 closed-loop scenario (ROS params-file form).
# Loaded by launch_rig after heli_model_sim's own params file(s), so these override.
/**:
  ros__parameters:
    pacing: lockstep            # lockstep | realtime (launch_rig --realtime switches)
    real_time_factor: 1.0       # realtime pacing only
    lockstep_timeout: 1.0       # wall s to wait for the command of sample k before counting a miss
    lockstep_clock_every: 5     # lockstep: /clock every 5th sample (10 Hz of sim time; realtime: every sample)
    initial_rpy: [0.0, 0.0, 0.0]  # rad, FLU ZYX: the thesis starts at phi = theta = psi = 0
    hold_s: 2.0                 # gimbal held still while the estimator aligns (= sim_cekf alignment_samples / 50 Hz)
    noise_enabled: true
    seed: 0
