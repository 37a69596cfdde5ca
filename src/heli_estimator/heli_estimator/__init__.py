"""CEKF attitude estimator (TRIAD + gyro propagation): numpy core and node."""
