"""imu/raw_counts (added for heli_interface's calibrate tool) resolves under the namespace."""

from heli_msgs_py import topics


def test_raw_counts_topic_is_relative_and_distinct():
    assert topics.IMU_RAW_COUNTS == "imu/raw_counts"
    assert topics.absolute(topics.IMU_RAW_COUNTS) == "/heli/imu/raw_counts"
    names = [v for k, v in vars(topics).items() if k.isupper() and isinstance(v, str) and k != "NAMESPACE"]
    assert names.count(topics.IMU_RAW_COUNTS) == 1
