# plant_node in the fig. 4.13 closed-loop scenario (ROS params-file form).
# Loaded by launch_rig after heli_model_sim's own params file(s), so these override; only what differs
# from those and the code's defaults (pacing is launch_rig's: lockstep, --realtime switches; the thesis
# starts at initial_rpy 0; noise on, seed 0).
/**:
  ros__parameters:
    lockstep_timeout: 1.0       # wall s to wait for the command of sample k before counting a miss
    lockstep_clock_every: 5     # lockstep: /clock every 5th sample (10 Hz of sim time; realtime: every sample)
    hold_s: 2.0                 # gimbal held still while the estimator aligns (= sim_cekf alignment_samples / 50 Hz)
