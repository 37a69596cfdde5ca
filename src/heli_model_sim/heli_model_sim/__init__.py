"""Nonlinear helicopter-on-gimbal plant, simulated SEN-10724 and sim-time clock."""
