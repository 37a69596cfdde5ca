# The PID with a lead on roll and pitch (issue 24; README "PID": <axis>.lead_time_constant T,
# .lead_ratio a, .setpoint_weight b) and the D term on the body rates, as a whole gains set:
# roll and pitch sit behind the flybar's 0.3 s lag and are open-loop unstable, where the PID alone
# cannot reach the default spec's margins (heli_bringup README, "Tuner"). Load AFTER pid.yaml:
#   --ros-args --params-file .../pid.yaml --params-file .../pid_lead.yaml
# The tuner's starting point for tune --lead: tune --controller pid --params pid.yaml pid_lead.yaml --lead
# Found on belt_cpx.yaml's hover linearisation (per axis: 48 Sobol points of p, i, d, T, a, b, then
# Nelder-Mead on the fig. 4.13 step criteria x 0.8 + the margins' shortfall from 8 dB / 55 deg;
# yaw: the rate-mode tune's). On that loop: roll GM 11.8 dB / PM 49.4 deg, pitch 16.0 dB / 61.1 deg,
# yaw no crossing / 61.7 deg; every fig. 4.13 step meets spec_default.yaml linear and nonlinear
# (closed_loop, estimator in the loop). Servo travel is high: the lead's high-frequency gain 1 / a
# passes the gyro's noise and the rotor's vibration (heli_bringup README, issue-24 PID paragraph).
/**:
  ros__parameters:
    roll.derivative_on: rate
    roll.p: 62.13
    roll.i: 117.0
    roll.d: 11.46
    roll.lead_time_constant: 0.0678
    roll.lead_ratio: 0.03
    roll.setpoint_weight: 0.367
    pitch.derivative_on: rate
    pitch.p: 83.20
    pitch.i: 199.7
    pitch.d: 9.837
    pitch.lead_time_constant: 0.2465
    pitch.lead_ratio: 0.03
    pitch.setpoint_weight: 0.02
    yaw.derivative_on: rate
    yaw.p: 108.1
    yaw.i: 0.01
    yaw.d: 17.09
