# cekf_node in the fig. 4.13 scenario: short initial alignment (2 s at 50 Hz), during
# which the plant holds the rig still (sim_plant.yaml hold_s).
/**:
  ros__parameters:
    alignment_samples: 100
