# ROS parameters of plant_node (heli_model_sim). Load with --ros-args --params-file.
/**:
  ros__parameters:
    pacing: lockstep            # lockstep | realtime (DESIGN.md, Time)
    real_time_factor: 1.0       # realtime pacing: sim seconds per wall second
    lockstep_timeout: 0.5       # wall s to wait for the command answering sample k; then a miss, last command reused
    initial_rpy: [0.0, 0.0, 0.0]   # rad, FLU ZYX initial attitude of the rig
    hold_s: 0.0                 # sim s the gimbal is held still at the initial attitude (sensors stream)
    noise_enabled: true         # sensor noise + gyro bias drift
    seed: 0                     # RNG seed of the simulated SEN-10724
    model_file: ""              # "" = share/heli_model_sim/config/belt_cpx.yaml
    sensor_file: ""             # "" = share/heli_model_sim/config/sen10724_sim.yaml
    calibration_file: ""        # "" = convert raw counts with the board truth; else a calibration YAML (key 'calibration')
    rotors_on: true             # main + tail rotor spinning (thesis 4.5.1 runs with both stopped)
    dt: 0.002                   # s, internal RK4 step (<= 2 ms)
    sample_period: 0.02         # s, sensor / command period (50 Hz, thesis 4.2)
    # initial_command (U_col, U_lat, U_lon, U_ped until the first good command): default [hover_collective of belt_cpx.yaml, 0, 0, 0]
    diagnostics_period: 1.0     # wall s between /diagnostics messages
