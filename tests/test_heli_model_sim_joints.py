"""plant_node's simulated gimbal pots (issue 23) as a real process: joint_states through the pots' ADC
and the same reader as interface_node, stamped with the Imu sample, equal to the true attitude
within the ADC's resolution; none without joint_fields."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import QuaternionStamped
from sensor_msgs.msg import Imu, JointState

from harness import wait_for
from heli_msgs_py import topics
from heli_msgs_py.joints import ADC_MAX
from heli_msgs_py.pot_sim import NOMINAL_TRAVEL_RAD
from heli_msgs_py.quaternion import to_euler_zyx

pytestmark = pytest.mark.node
LSB = NOMINAL_TRAVEL_RAD / (ADC_MAX + 1)


def _stamp(m) -> int:
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


def _plant(procs, *params: str):
    extra = [x for p in params for x in ("-p", p)]
    return procs.node("heli_model_sim", "plant_node", "-p", "pacing:=realtime", "-p", "real_time_factor:=4.0",
                      "-p", "initial_rpy:=[0.2, -0.15, 0.3]", *extra)


def test_plant_pots_read_the_true_attitude(procs, probe):
    _plant(procs, "joint_fields:=3")
    js = probe.collect(JointState, topics.JOINT_STATES)
    gt = probe.collect(QuaternionStamped, topics.GROUND_TRUTH)
    imus = probe.collect(Imu, topics.IMU_RAW)
    wait_for(lambda: len(js) >= 100 and len(gt) >= 100, 40, "100 joint_states and ground truth")
    with probe.lock:
        truth = {_stamp(m): m.quaternion for m in gt}
        imu_stamps = {_stamp(m) for m in imus}
        got = list(js[-80:])
    n = 0
    for m in got:
        assert _stamp(m) in imu_stamps
        q = truth.get(_stamp(m))
        if q is None:
            continue
        r, p, y = to_euler_zyx(np.array([q.w, q.x, q.y, q.z]))
        want = {"gimbal_roll": r, "gimbal_pitch": p, "gimbal_yaw": y}
        for name, pos in zip(m.name, m.position, strict=True):
            assert abs(pos - want[name]) <= 2.5 * LSB, (name, pos, want[name])  # quantisation + 1 mV noise
        n += 1
    assert n >= 50


def test_plant_without_pots_has_no_joint_states(procs, probe):
    _plant(procs)
    imus = probe.collect(Imu, topics.IMU_RAW)
    wait_for(lambda: len(imus) >= 50, 40, "50 Imu samples")
    assert f"{topics.NAMESPACE}/{topics.JOINT_STATES}" not in dict(probe.node.get_topic_names_and_types())


def test_launch_rig_joints_records_the_pots_from_sample_0(procs, tmp_path):
    """launch_rig --joints in lockstep: the plant starts once the recorder reads joint_states too
    (start_joint_subscribers), so the bag has a joint_states message for every sample from sample 0
    (before, the recorder matched on imu/data_raw alone and the bag lost the first 128-319 pots)."""
    import yaml

    from harness import executable

    out = tmp_path / "run"
    p = procs.start("launch_rig", [executable("heli_bringup", "launch_rig"), "--joints", "--duration", "4", "--out", out,
                                   "--no-review"])
    wait_for(lambda: not p.alive(), 180.0, "launch_rig to finish the 4 s run", poll=0.5)
    assert p.popen.returncode == 0, p.log()[-4000:]
    meta = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts["/heli/imu/data_raw"] == 201, counts
    assert counts[topics.absolute(topics.JOINT_STATES)] == counts["/heli/imu/data_raw"], counts
