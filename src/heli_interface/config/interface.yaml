# interface_node parameters (ROS params-file form). Load with
#   interface_node --ros-args --params-file share/heli_interface/config/interface.yaml
# Physical values of the Belt CPX rig. The servo travel (which input moves which servo, centre, gain,
# end stops) is heli_msgs_py's actuator_limits.yaml, the one source for interface and plant.
/**:
  ros__parameters:
    backend.type: serial            # rig backend: serial | i2c (entry-point group heli_rig.backends)
    frame_id: imu_link
    linear_acceleration_stddev: 0.04   # m/s^2 (ADXL345 ~1 LSB rms at 50 Hz)
    angular_velocity_stddev: 0.0066    # rad/s (ITG-3200 0.38 deg/s rms)
    magnetic_field_stddev: 3.0e-7      # T (HMC5843 ~3 mGa)
    calibration_file: ""            # YAML written by `calibrate`; empty = datasheet gains, zero bias
    actuator_limits_file: ""        # servo travel; empty = share/heli_msgs_py/config/actuator_limits.yaml (plant_node's too)
    rate_hz: 50.0                   # Hz; the fail-safe timeout is failsafe.timeout_samples / rate_hz
    publish_raw_counts: true
    failsafe.timeout_samples: 5     # 5 periods = 100 ms at 50 Hz without a valid sample / command -> latched
    failsafe.start_latched: false
    command.stamp_max_age_s: 0.1    # accept command stamps in [latest sample - 0.1 s, latest sample + 0.02 s]
    command.stamp_max_lead_s: 0.02
    serial.port: /dev/ttyUSB0
    serial.baud: 115200
    serial.channel_order: [esc, collective_servo, lateral_servo, longitudinal_servo, tail_servo]
    serial.separator: ""
    serial.reconnect_backoff_max_s: 0.5
    i2c.bus: "1"
    i2c.block_read: true
    i2c.pca9685_address: 64         # 0x40
    i2c.pwm_hz: 50.0
    i2c.osc_hz: 25000000.0
    collective_servo.pca9685_channel: 0
    lateral_servo.pca9685_channel: 1
    longitudinal_servo.pca9685_channel: 2
    tail_servo.pca9685_channel: 3
    esc.idle_throttle: 0.0
    esc.run_throttle: 0.5
    esc.arm_s: 2.0
    esc.ramp_per_s: 0.25
    esc.pca9685_channel: 4
