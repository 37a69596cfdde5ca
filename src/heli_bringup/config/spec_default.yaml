# Default performance spec of the closed loop (issue 24; schema: heli_bringup.perf_spec,
# docs/INTERFACES.md "Performance spec"), for every axis on the fig. 4.13 steps. Read by
# `review --spec`, `launch_rig --spec` and `tune --spec`.
# Step criteria of thesis 2.7, around the final value y_ss (the mean of the step's last second),
# measured on the attitude the controller sees (the estimate): e_ss against ground truth also
# holds the estimator's bias, which no gains remove (the review prints it beside).
# A step's window (y_ss, overshoot, settling) runs from its reference change to the next reference
# change of ANY axis, not to this axis' own next change (a step response answers one input change;
# heli_bringup.perf_spec). Another axis' step while this one holds is a separate figure, the peak
# deviation from the held reference (the review and the tune report list it); an axis may judge it
# with the optional key coupling_deg (deg, at most). This default does not.
description: "issue 24 default: overshoot <= 10 %, settling into +-5 % <= 2.5 s, |e_ss| <= 0.3 deg, GM >= 6 dB, PM >= 45 deg"
roll:
  overshoot_pct: 10.0      # % of the step |A|, at most
  settling_s: 2.5          # s into the band, at most
  settling_band_pct: 5.0   # % of |A| around y_ss
  ess_deg: 0.3             # |ref - y_ss|, at most
pitch:
  overshoot_pct: 10.0
  settling_s: 2.5
  settling_band_pct: 5.0
  ess_deg: 0.3
yaw:
  overshoot_pct: 10.0
  settling_s: 2.5
  settling_band_pct: 5.0
  ess_deg: 0.3
gain_margin_db: 6.0        # every loop, on the linearisation, at least
phase_margin_deg: 45.0     # at least
