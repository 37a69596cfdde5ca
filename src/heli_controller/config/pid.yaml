# pid_node parameters (ROS params-file form). Defaults = thesis table 4.6 gains.
# On the heli_model_sim plant table 4.6 does not reach < 0.5 deg steady-state error in pitch
# (Ki = 0.01: no integral action) and yaw (Kd = 50: slowest mode -0.2 +- 0.4j rad/s); load
# pid_tuned.yaml after this file for the gains that do (README.md, "Closed loop").
# Use floats (30.0, not 30): the parameters are typed double.
# Every numeric parameter has a finite range (README.md "Parameters"): gains [0, 1000],
# clamps [-1000, 1000] PID units (+-1000 = no clamp), model inputs / driver limits and offsets
# [-1, 1] (the servo travel), driver gains [-10, 10], time constants [0, 1000] s.
# Frames: the PIDs work on FLU ZYX angles (attitude is FLU). The model inputs keep the
# thesis' sign conventions (z-down pitch/yaw): the signs of driver.*.gain carry the
# conversion (see src/heli_controller/README.md, 'Signs').
/**:
  ros__parameters:
    controller.type: pid   # pid | lqr (heli_controller.controller.REGISTRY); read-only: set at start
    rates.source: imu      # body rates for controllers that use them: imu (imu/data, sensor_msgs/Imu) | vector3 (ground_truth/rates)
    # roll: table 4.6 (Kp, Ki, Kd) = (50, 40, 10); error in rad
    roll.p: 50.0
    roll.i: 40.0
    roll.d: 10.0
    roll.i_clamp_max: 1000.0   # PID units, range [-1000, 1000]; +-1000 = no clamp (finite sentinel, no inf)
    roll.i_clamp_min: -1000.0
    roll.u_clamp_max: 1000.0   # the driver limits below also bound the PID output
    roll.u_clamp_min: -1000.0
    roll.antiwindup_strategy: back_calculation   # none | back_calculation | conditional_integration
    roll.tracking_time_constant: 0.0   # s; 0 = sqrt(Kd/Ki)
    roll.error_deadband: 0.0
    roll.derivative_filter_time_constant: 0.0   # s; 0 = eq. 2.21 difference
    roll.derivative_on: measurement   # measurement | error (eq. 2.21)
    # pitch: table 4.6 (Kp, Ki, Kd) = (30, 0.01, 10); error in rad
    pitch.p: 30.0
    pitch.i: 0.01
    pitch.d: 10.0
    pitch.i_clamp_max: 1000.0   # PID units, range [-1000, 1000]; +-1000 = no clamp (finite sentinel, no inf)
    pitch.i_clamp_min: -1000.0
    pitch.u_clamp_max: 1000.0   # the driver limits below also bound the PID output
    pitch.u_clamp_min: -1000.0
    pitch.antiwindup_strategy: back_calculation   # none | back_calculation | conditional_integration
    pitch.tracking_time_constant: 0.0   # s; 0 = sqrt(Kd/Ki)
    pitch.error_deadband: 0.0
    pitch.derivative_filter_time_constant: 0.0   # s; 0 = eq. 2.21 difference
    pitch.derivative_on: measurement   # measurement | error (eq. 2.21)
    # yaw: table 4.6 (Kp, Ki, Kd) = (20, 10, 50); error in rad
    yaw.p: 20.0
    yaw.i: 10.0
    yaw.d: 50.0
    yaw.i_clamp_max: 1000.0   # PID units, range [-1000, 1000]; +-1000 = no clamp (finite sentinel, no inf)
    yaw.i_clamp_min: -1000.0
    yaw.u_clamp_max: 1000.0   # the driver limits below also bound the PID output
    yaw.u_clamp_min: -1000.0
    yaw.antiwindup_strategy: back_calculation   # none | back_calculation | conditional_integration
    yaw.tracking_time_constant: 0.0   # s; 0 = sqrt(Kd/Ki)
    yaw.error_deadband: 0.0
    yaw.derivative_filter_time_constant: 0.0   # s; 0 = eq. 2.21 difference
    yaw.derivative_on: measurement   # measurement | error (eq. 2.21)
    # output driver (fig. 4.12): roll -> lateral, pitch -> longitudinal, yaw -> pedal
    # driver.collective (U_col held): not set here; its default is the plant model's hover_collective
    # (config/lqr_plant.yaml's collective, from belt_cpx.yaml); launch_rig and closed_loop set the model file's.
    # Driver gains: model input per PID output unit (PID error in rad). Magnitudes chosen on the
    # heli_model_sim plant (closed-loop sweep, README.md); signs from the plant's input conventions:
    # U_lat > 0 -> +roll (same in FLU); U_lon > 0 -> +thesis pitch = -FLU pitch (gain < 0);
    # U_ped > 0 -> -thesis yaw = +FLU yaw (gain > 0). U_ped is the tail-rotor thrust command (N).
    driver.lateral.gain: 0.3
    driver.lateral.offset: 0.0
    driver.lateral.min: -1.0
    driver.lateral.max: 1.0
    driver.longitudinal.gain: -0.2
    driver.longitudinal.offset: 0.0
    driver.longitudinal.min: -1.0
    driver.longitudinal.max: 1.0
    driver.pedal.gain: 0.02
    driver.pedal.offset: 0.0
    driver.pedal.min: -1.0
    driver.pedal.max: 1.0
    # controller.type lqr (heli_controller/lqr.py, README "LQR"): weights of the 50 Hz design on
    # config/lqr_plant.yaml; every change recomputes the gain. Q entries [0, 1e6], R entries [1e-3, 1e6].
    # U_col: driver.collective above, as for the PID.
    lqr.q_attitude: [1000.0, 1000.0, 1000.0]   # roll, pitch, yaw error, 1/rad^2
    lqr.q_rates: [20.0, 20.0, 20.0]         # p, q, r, s^2/rad^2
    lqr.q_flapping: 0.0                     # each of the 4 flapping angles, 1/rad^2
    lqr.q_integral: [3000.0, 3000.0, 3000.0]   # integral of the roll, pitch, yaw error, 1/(rad s)^2
    lqr.r: [3.0, 3.0, 1000.0]               # U_lat, U_lon, U_ped, 1/input^2
    lqr.rate_filter_time_constant: 0.05     # s, low-pass of the measured body rates (gyro vibration; 0 = none); [0, 1]
    lqr.integral_limit: 1.0                 # rad s per axis, anti-windup bound; [0, 100]
    lqr.plant_file: ""                      # '' = share/heli_controller/config/lqr_plant.yaml (read-only)
    reference.profile: zero   # topic | zero | fig_4_13
    reference.start_time: -1.0   # ROS time s; < 0 = first attitude after selecting the profile
    sample_period: 0.02   # s, 50 Hz; range [0.001, 1]
    stale_samples: 3      # attitude older than 3 x sample_period on the node clock stops the output; [1, 1000]
    stamp_window: 1.0     # s: attitude stamps further ahead of / behind the node clock are rejected; [0.01, 60]
    diagnostics_period: 1.0   # s, steady clock; [0.05, 60]
    # identification excitation (heli_controller/excitation.py, issue 16): u = u_PID + u_exc, saturated
    excitation.profile: none        # none | doublet | 3211 | multisine | chirp
    excitation.channels: attitude   # all | attitude | cyclic | <channel> | comma list of channels
    excitation.amplitude: 1.0       # x excitation.DEFAULT_AMPLITUDE per channel; [0, 5]
    excitation.pulse: 0.5           # s, doublet / 3211 unit pulse; [0.05, 5]
    excitation.period: 20.0         # s, multisine period / chirp sweep; [2, 600]
    excitation.duration: 3600.0     # s of excitation; [0, 1e6]
    excitation.delay: 3.0           # s after the start (hold + alignment first); [0, 600]
    excitation.start_time: -1.0     # ROS time s; < 0 = first attitude after selecting the profile
