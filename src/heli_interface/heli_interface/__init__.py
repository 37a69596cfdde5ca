"""Real rig interface: serial (Arduino) and I2C (Raspberry Pi) backends, calibration,
actuator mapping, fail-safe watchdog, calibration tool."""
