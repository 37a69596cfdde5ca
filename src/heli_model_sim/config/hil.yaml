# ROS parameters of hil_node (heli_model_sim; firmware in the loop, issue 22). Load with
#   hil_node --ros-args --params-file share/heli_model_sim/config/hil.yaml
# launch_rig --hil loads it and sets link and calibration_file for the run.
/**:
  ros__parameters:
    link: /tmp/heli_hil_tty     # pty symlink = interface_node's serial.port
    elf: ""                     # '' = firmware/build/heli_rig.elf (make -C firmware), env HELI_FIRMWARE_ELF
    model_file: ""              # '' = belt_cpx.yaml (plant_node's)
    sensor_file: ""             # '' = sen10724_sim.yaml (the board's true imperfections)
    calibration_file: ""        # the host's calibration ('' = the board truth)
    actuator_limits_file: ""    # '' = heli_msgs_py's actuator_limits.yaml (interface_node's)
    dt: 0.002                   # s, plant RK4 step
    chunk_s: 0.001              # s of AVR time per chunk
    max_lag_s: 0.06             # s: a lag up to this is caught up, a larger one slipped and counted
    rt_priority: 10             # SCHED_RR priority of the stepping thread (0 = none; refused: nice -10)
    initial_rpy: [0.0, 0.0, 0.0]
    hold_s: 2.0                 # s: gimbal held at least this long and until the rotor is on
    rotor_on_throttle: 0.4      # ESC throttle (from its pulse) at which the rotor spins
    noise_enabled: true
    seed: 0
    diagnostics_period: 1.0
    log_dir: ""                 # benches: rx.csv, pulses.csv, board.csv
    reopen_gap_s: 0.5           # s without a pty after SIGUSR1
