# cekf_node in the fig. 4.13 scenario: short initial alignment (2 s at 50 Hz), during
# which the plant holds the rig still (sim_plant.yaml hold_s).
# eskf.level_reference (issue 27): the plant's rig frame is z along gravity (the model's, held level
# at the start), so the estimate's frame is that too: the alignment window's noisy mean vertical
# (0.88 m/s^2 of low-frequency vibration / g / sqrt(100) = 0.5 deg per axis) is measured as a tilt and
# averaged away instead of being kept as the frame's vertical (heli_estimator README, "The main job").
# eskf.accel_noise_from_window: the adaptive accel noise starts at the window's measured vibration
# (the rotor already runs in the window), not at the first innovation squared.
# Both opt-in in the estimator (level_reference: the contract's rig frame is the initial attitude;
# accel_noise_from_window: +3.5 % p90 in the benchmark family's vibration class, seeds 100-109), on
# here: fig. 4.13 run 0.652 -> 0.483 deg estimator RMS. closed_loop.Sensors (the offline loop) sets both.
/**:
  ros__parameters:
    alignment_samples: 100
    eskf:
      level_reference: true
      accel_noise_from_window: true
