# Simulated SparkFun SEN-10724 (ADXL345 + ITG-3200 + HMC5843) used by plant_node.
# Loaded by heli_msgs_py.sen10724_sim.load_sensor_config (NOT a ROS params file); plant_node's
# default (sensor_file ''), heli_model_sim.model_params.default_sensor_file().
#
# board: the simulated board's TRUE imperfections, in the form read by
#   heli_msgs_py.sen10724.Sen10724Calibration.from_dict (v_body = axis_map @ M @ (raw - bias)).
#   Raw counts are generated with the exact inverse, so converting them with this same
#   calibration (plant_node's default) returns the true signals within noise + quantisation.
board:
  accel:
    bias: [-5.5, -39.0, -9.5]             # counts, thesis table 4.3 (ADXL345 bias)
    scale: [0.0034, 0.003, 0.0038]        # g/count, thesis table 4.3 (scale correction 1/(max - bias), eq. 3.6)
    axis_map: ["x", "y", "z"]             # board -> body FLU: identity for specific force in FLU (heli_msgs_py.sen10724 doc)
  gyro:
    bias: [-22.0700, 44.9130, -4.1950]    # counts, thesis table 4.4 (ITG-3200 static bias)
    # no scale in the thesis: datasheet 14.375 LSB/(deg/s) (erratum 14)
    axis_map: ["x", "y", "z"]
  mag:
    bias: [77.3798, 161.385, -144.782]    # counts, hard iron, thesis table 4.5
    matrix: [0.83181, 0.00763019, -0.0193070,
             0.00763019, 0.884438, -0.0228394,
             -0.0193070, -0.0228394, 0.992902]   # soft iron M_s, thesis eq. 4.3 (x datasheet 1300 LSB/Ga)
    axis_map: ["x", "y", "z"]

# noise: heli_msgs_py.sen10724_sim.SensorNoise (1-sigma per sample, SI)
noise:
  accel_std: 0.04          # m/s^2, ADXL345 datasheet ~1 LSB rms at 256 LSB/g (3.9 mg) and 50 Hz
  gyro_std: 0.0066         # rad/s, ITG-3200 datasheet total rms noise 0.38 deg/s
  mag_std: 3.0e-7          # T, HMC5843 datasheet noise floor ~0.4 LSB at 1300 LSB/Ga (~3 mGa)
  gyro_bias_walk: 1.0e-5   # rad/s/sqrt(s), slow bias drift; estimate (datasheet gives no random walk)
  gyro_bias: [0.0, 0.0, 0.0]   # rad/s, initial bias beyond the calibrated one (table 4.4 is in board.gyro.bias)

# vibration: heli_msgs_py.sen10724_sim.VibrationModel, while the rotor turns (plant_node passes the
# model's rotor speed, belt_cpx.yaml main_rotor.speed = 230 rad/s = 36.6 Hz, 0 with rotors_on false).
# Estimates for a small 2-blade heli on the rig (no measurement in the thesis): ~0.2 g rms per
# axis at the board, as the benchmark family's mid range (bench/estimator_family.py: 0-0.5 g).
# Read at 50 Hz, 1P aliases to 13.4 Hz and 2P (73.2 Hz) to 23.2 Hz. The board's offset from the
# pivot is the model's imu_position (belt_cpx.yaml): the model adds w' x r + w x (w x r) to the
# specific force and the angular part below gives alpha x r here.
vibration:
  tones:
    - order: 1.0                 # 1P: rotor imbalance, rotating in the rotor plane (x, y in quadrature)
      accel: [3.0, 3.0, 0.5]     # m/s^2 amplitude at the board
      angular: [10.0, 10.0, 0.0] # rad/s^2 amplitude of the airframe about the pivot (gyro: 0.04 rad/s)
      rotating: true
    - order: 2.0                 # 2P: blade passage, mostly vertical
      accel: [0.3, 0.3, 2.0]     # m/s^2
  accel_broadband_std: 0.8       # m/s^2 per axis per sample (airframe, motor, gears)
  gyro_broadband_std: 0.002      # rad/s per axis per sample
  accel_bandwidth_hz: 50.0       # ADXL345 output filter = ODR/2 (BW_RATE 0x0A default: ODR 100 Hz)
  gyro_bandwidth_hz: 42.0        # ITG-3200 DLPF_CFG 3 (erratum 14)
