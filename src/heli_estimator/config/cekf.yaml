# heli_estimator tuned default (cekf_node --ros-args --params-file this file).
# Matrices use the annex III form eye(n)*a + ones(n)*b, given as [a, b].
# Tuned on bench/bench_estimator.py (SEN-10724 noise: accel 0.04 m/s^2, gyro 0.0066 rad/s,
# mag 0.3 uT per sample at 50 Hz); see src/heli_estimator/README.md for the numbers.
/**:
  ros__parameters:
    mode: cekf                  # cekf | gyro_only | triad_only
    triad_variant: symmetric    # symmetric (eq. 2.9) | black
    reference_frame: rig        # rig (initial attitude = identity, thesis) | enu
    alignment_samples: 1000     # static window: gyro bias + TRIAD references (20 s at 50 Hz)
    magnetic_declination: 0.0   # rad, east of true north (enu only)
    mag_bias: [0.0, 0.0, 0.0]   # T, subtracted from imu/mag
    p0: [1.0e-6, 0.0]           # P after alignment, quaternion units^2
    p_align: 1.0                # P published while aligning
    q0: [2.0e-9, 0.0]           # Q0 added every prediction
    r0: [1.0e-6, 0.0]           # R0 (5x5)
    eta_u: [4.4e-5, 0.0]        # gyro noise (rad/s)^2  (0.0066 rad/s)^2
    eta_accel: [3.2e-3, 0.0]    # accel noise (m/s^2)^2, 2 x (0.04 m/s^2)^2 (tuned)
    eta_mag: [7.0e-14, 0.0]     # mag noise T^2, 0.7 x (0.32 uT)^2 (tuned)
    gates: true                 # beyond the thesis: accel / mag gates
    accel_gate: 0.25            # | |a|/g - 1 | above this: no correction
    accel_soft: 0.0             # R *= 1 + (| |a|/g - 1 |/accel_soft)^2, 0 = off
    accel_noise_tau: 1.0        # s, EMA of (|a|-g)^2 added to eta_accel (vibration), 0 = off
    mag_norm_gate: 0.05         # | |m|/|m_ref| - 1 | above this: gravity-only
    mag_dip_gate: 0.035         # rad (2 deg) + 3 x vibration tilt noise
    heading_std: 1.0            # rad, heading std of the gravity-only comparison
    use_s: true                 # correlated gain (S != 0) in the gravity-only correction
    gyro_bias_online: true      # integral gyro-bias estimate (slow: tracks the bias walk, see README)
    gyro_bias_gain: 0.0015
    gyro_bias_max: 0.05         # rad/s
    dt_nominal: 0.02            # s
    dt_max: 0.2                 # s
    mag_wait: 0.01              # s (wall), longest wait for the imu/mag sample of an imu stamp
    diagnostics_period: 1.0     # s
    frame_id: imu_link
