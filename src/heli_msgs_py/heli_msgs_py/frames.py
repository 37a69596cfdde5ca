"""Frame ids (REP-103 / REP-105 / REP-145)."""

IMU_FRAME = "imu_link"  # sensor frame of imu/data_raw, imu/mag
BODY_FRAME = "base_link"  # FLU body frame of the helicopter
REFERENCE_FRAME = "rig_initial"  # estimator reference = rig's initial attitude (thesis)
WORLD_ENU = "world"  # ENU world frame
