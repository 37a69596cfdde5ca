# Physical input limits of the rig's actuators: the ONE source of truth for
# interface_node (U -> servo angle) and plant_node (input saturation)
# (DESIGN.md "Health, stamps and fail-safe"). Loaded by heli_msgs_py.actuator_limits.load().
#
# Per model input (heli_msgs_py.channels.ACTUATOR_CHANNELS) the servo that moves it and
# that servo's travel on the Belt CPX rig (Arduino Servo.write degrees, 0..180):
#     angle = centre_deg + gain_deg * U            (deg; gain sign = direction)
#     U range = [(min_deg - centre_deg) / gain_deg, (max_deg - centre_deg) / gain_deg]   (sorted)
# The servo's mechanical end stops min_deg/max_deg bound U; nothing beyond them exists on
# the real rig, so the plant saturates its inputs there too. Units of U are the model's
# (thesis eq. 3.13-3.19): U_col, U_lat, U_lon blade/cyclic pitch, U_ped tail thrust.
actuator_limits:
  collective:   {servo: collective_servo,   centre_deg: 90.0, gain_deg: 40.0, min_deg: 50.0, max_deg: 130.0}
  lateral:      {servo: lateral_servo,      centre_deg: 90.0, gain_deg: 40.0, min_deg: 50.0, max_deg: 130.0}
  longitudinal: {servo: longitudinal_servo, centre_deg: 90.0, gain_deg: 40.0, min_deg: 50.0, max_deg: 130.0}
  pedal:        {servo: tail_servo,         centre_deg: 90.0, gain_deg: 40.0, min_deg: 50.0, max_deg: 130.0}
