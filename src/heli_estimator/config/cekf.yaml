# heli_estimator default (cekf_node --ros-args --params-file this file) = the config dataclasses' defaults
# (heli_estimator.base.CommonConfig and each implementation's block; README.md "Estimators").
# estimator.type picks the implementation; each has its own block, <type>.<field> as ROS parameters.
# eskf: error-state filter (heli_estimator.eskf), tuned on the tuning seeds of bench/estimator_family.py only;
# cekf: the thesis' filter with errata, tuned on bench/bench_estimator.py. Matrices (cekf, triad_only,
# gyro_only) use the annex III form eye(n)*a + ones(n)*b, given as [a, b].
/**:
  ros__parameters:
    estimator:
      type: eskf                # eskf | cekf | triad_only | gyro_only (set at start-up: read-only at run time)
    # --- every estimator
    triad_variant: symmetric    # symmetric (eq. 2.9) | black: TRIAD of the alignment / debug output / comparisons
    reference_frame: rig        # rig (initial attitude = identity, thesis) | enu
    alignment_samples: 1000     # static window: gyro bias + TRIAD references (20 s at 50 Hz)
    magnetic_declination: 0.0   # rad, east of true north (enu only)
    mag_bias: [0.0, 0.0, 0.0]   # T, subtracted from imu/mag
    p_align: 1.0                # P published while aligning, quaternion units^2
    dt_nominal: 0.02            # s, used when stamps give no usable dt
    dt_max: 0.2                 # s, a larger stamp step is replaced by dt_nominal (counted)
    eskf:
      gates: true                     # chi-square innovation gates + field norm / dip gates
      mag_norm_gate: 0.05             # | |m|/|m_ref| - 1 | above this: no heading correction
      mag_dip_gate: 0.035             # rad (2 deg) + 3 tilt sigma
      gyro_bias_online: true          # gyro-bias states (false: the alignment's bias, fixed)
      gyro_bias_max: 0.05             # rad/s, clamp of the bias states
      imu_position: [0.0, 0.0, 0.0]   # m, IMU offset from the pivot, body FLU: prior of the lever-arm states
      lever_arm_compensation: true    # remove w' x r + w x (w x r) from the specific force
      lever_arm_wdot: true            # with the w' x r term (three-point gyro derivative)
      lever_arm_std: 0.05             # m, prior std of the online lever-arm states (0: r = imu_position fixed)
      gyro_delay: 0.005               # s, the gyro sample is the rate this long before its stamp (interval mean 0.01, plant 0)
      gyro_delay_std: 0.005           # s, prior std of the online gyro-delay state (0: fixed)
      accel_delay: 0.0                # s, accelerometer output-filter lag (ADXL345 at ODR 50 Hz: ~0.009)
      gyro_std: 0.0066                # rad/s per sample (ITG-3200 datasheet, 0.38 deg/s rms)
      gyro_scale_std: 0.01            # per-axis gyro scale uncertainty (rate-proportional angle noise)
      gyro_scale_state_std: 0.0       # prior std of per-axis gyro scale-error states (0: none; 0.01 worse on the tuning seeds)
      gyro_bias_walk: 1.0e-4          # rad/s/sqrt(s), bias random walk of the bias states
      gyro_bias_std0: 0.01            # rad/s, bias prior when the alignment window is not static
      attitude_std0: 0.002            # rad, floor of the initial attitude std
      accel_std: 0.04                 # m/s^2 per axis, floor of the accelerometer noise (ADXL345 ~1 LSB)
      accel_adapt_tau: 1.0            # s, EMA of the innovation^2: adaptive accel noise (vibration), 0 = fixed
      accel_chi2: 16.3                # chi-square gate of the accel innovation (3 dof, 99.9 %), 0 = off
      mag_std: 3.0e-7                 # T per axis (HMC5843)
      mag_update: heading             # heading (rotation about the vertical only) | vector (ablation)
      mag_chi2: 10.8                  # chi-square gate of the heading innovation (1 dof, 99.9 %), 0 = off
      mag_trust_delay: 0.5            # s of undisturbed field (norm, dip) before heading corrections resume
      mag_reject_timeout: 10.0        # s of innovation-only rejections with an undisturbed field: accept again
    cekf:
      p0: [1.0e-6, 0.0]           # P after alignment, quaternion units^2
      q0: [2.0e-9, 0.0]           # Q0 added every prediction
      r0: [1.0e-6, 0.0]           # R0 (5x5)
      eta_u: [4.4e-5, 0.0]        # gyro noise (rad/s)^2  (0.0066 rad/s)^2
      eta_accel: [3.2e-3, 0.0]    # accel noise (m/s^2)^2, 2 x (0.04 m/s^2)^2 (tuned)
      eta_mag: [7.0e-14, 0.0]     # mag noise T^2, 0.7 x (0.32 uT)^2 (tuned)
      gates: true                 # beyond the thesis: accel / mag gates
      accel_gate: 0.25            # | |a|/g - 1 | above this: no correction
      accel_soft: 0.0             # R *= 1 + (| |a|/g - 1 |/accel_soft)^2, 0 = off
      mag_norm_gate: 0.05         # | |m|/|m_ref| - 1 | above this: gravity-only
      mag_dip_gate: 0.035         # rad (2 deg) + 3 x vibration tilt noise
      accel_noise_tau: 1.0        # s, EMA of (|a|-g)^2 added to eta_accel (vibration), 0 = off
      heading_std: 1.0            # rad, heading std of the gravity-only comparison
      use_s: true                 # correlated gain (S != 0) in the gravity-only correction
      gyro_bias_online: true      # integral gyro-bias estimate (slow: tracks the bias walk, see README)
      gyro_bias_gain: 0.0015      # fraction of the correction rate fed to the bias per sample
      gyro_bias_max: 0.05         # rad/s
    triad_only:
      p0: [1.0e-6, 0.0]           # P of the first output after the alignment window
      r0: [1.0e-6, 0.0]           # R0 (5x5) of the TRIAD comparison
      eta_accel: [3.2e-3, 0.0]    # accel noise (m/s^2)^2
      eta_mag: [7.0e-14, 0.0]     # mag noise T^2
      gates: true                 # skip samples with |a| off, gravity-only on a disturbed field
      accel_gate: 0.25
      accel_soft: 0.0
      mag_norm_gate: 0.05
      mag_dip_gate: 0.035         # rad
      accel_noise_tau: 1.0        # s
      heading_std: 1.0            # rad
    gyro_only:
      p0: [1.0e-6, 0.0]           # P after alignment
      q0: [2.0e-9, 0.0]           # Q0 added every prediction
      eta_u: [4.4e-5, 0.0]        # gyro noise (rad/s)^2
    # --- node
    mag_wait: 0.01              # s (wall), longest wait for the imu/mag sample of an imu stamp
    diagnostics_period: 1.0     # s
    frame_id: imu_link
