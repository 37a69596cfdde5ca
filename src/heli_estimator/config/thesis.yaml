# The thesis' own FKEC settings (annex III, FKEC.m lines 27, 75-82), as a profile:
#   P=eye(4)*5e-2+ones(4)*5e-3; Q0=eye(4)*5e-1+ones(4)*5e-3; R0=eye(5)*50+ones(5);
#   Eta_u=ones(3)*0.1+eye(3); Eta_s=ones(6)*0.1+eye(6); n=1000 alignment samples.
# FKEC.m works in counts for accel/mag: Eta_s (counts^2) is converted to SI per sensor
# with the board sensitivities (accel 1 count = 0.0333 m/s^2 at kA = 0.0034 g/count,
# mag 1 count = 7.7e-8 T), and its accel-mag cross terms (0.1 counts^2) are dropped
# (eta_s is block-diagonal here). No gates, no vibration model, no online bias: the
# thesis had none. Errata 1-6 are still applied (the update is not discarded, etc.).
/**:
  ros__parameters:
    estimator:
      type: cekf
    cekf:
      p0: [5.0e-2, 5.0e-3]
      q0: [5.0e-1, 5.0e-3]
      r0: [50.0, 1.0]
      eta_u: [1.0, 0.1]           # (rad/s)^2
      eta_accel: [1.1e-3, 1.1e-4] # (m/s^2)^2  (1 count^2, 0.1 count^2)
      eta_mag: [5.9e-15, 5.9e-16] # T^2
      gates: false
      accel_noise_tau: 0.0
      gyro_bias_online: false
