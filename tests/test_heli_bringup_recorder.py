"""recorder node as a real process: a probe publishes, the bag is read back by rosbags
AND independently by `mcap` + `mcap-ros2-support`; SIGKILL keeps the flushed data."""

from __future__ import annotations

import signal

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from harness import wait_for
from heli_bringup import bagio
from heli_msgs_py import convert
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.qos import SENSOR_SUB_QOS
from heli_msgs_py.timeutil import ns_to_stamp

IMU = "/heli/imu/data_raw"
CMD = "/heli/actuator_cmd"
EXTRA = "/heli/extra/best_effort"  # not a contract topic: found by the graph scan
OTHER = "/not_heli/ignored"  # outside the default selection


def _imu(k: int) -> Imu:
    return convert.imu_msg(k * 20_000_000, [0.001 * k, -0.002 * k, 0.5], [0.0, 0.1 * k, 9.81], "imu_link", gyro_cov=1e-4)


def _recorder_counts(diags: list, lock) -> dict[str, int]:
    """Latest per-topic counts the recorder reports in /diagnostics."""
    with lock:
        arrays = list(diags)
    for arr in reversed(arrays):
        for st in arr.status:
            if st.hardware_id == "recorder":
                v = values_of(st)
                return {k[len("count "):]: int(x) for k, x in v.items() if k.startswith("count ")}
    return {}


def test_recorded_bag_reads_back_with_rosbags_and_mcap(procs, probe, tmp_path):
    bag = tmp_path / "bag"
    rec = procs.node("heli_bringup", "recorder", "-p", f"output:={bag}", "-p", "flush_period:=0.3")
    diags = probe.collect(DiagnosticArray, "/diagnostics")
    pub_imu = probe.publisher(Imu, IMU)
    pub_cmd = probe.publisher(type(convert.command_msg(0, [0, 0, 0, 0])), CMD)
    pub_clock = probe.publisher(Clock, "/clock")
    pub_extra = probe.publisher(Vector3Stamped, EXTRA, SENSOR_SUB_QOS)
    pub_other = probe.publisher(Vector3Stamped, OTHER)
    sent: dict[str, dict[int, object]] = {IMU: {}, CMD: {}, "/clock": {}, EXTRA: {}}
    k = 0

    def publish_some() -> bool:
        nonlocal k
        k += 1
        m = _imu(k)
        pub_imu.publish(m)
        sent[IMU][k] = m
        c = convert.command_msg(k * 20_000_000, [0.018315, 0.01 * k, -0.02, 0.001 * k])
        pub_cmd.publish(c)
        sent[CMD][k] = c
        pub_clock.publish(Clock(clock=ns_to_stamp(k * 20_000_000)))
        sent["/clock"][k] = k
        pub_extra.publish(convert.rpy_stamped(k * 20_000_000, [k, 2 * k, 3 * k]))
        sent[EXTRA][k] = k
        pub_other.publish(convert.rpy_stamped(k, [0, 0, 0]))
        counts = _recorder_counts(diags, probe.lock)
        return all(counts.get(t, 0) >= 20 for t in sent)

    wait_for(publish_some, 30.0, "the recorder to report >= 20 messages on every probe topic", poll=0.02)
    assert procs.stop(rec, grace=10.0) == 0, rec.log()
    assert (bag / "metadata.yaml").exists()

    # --- rosbags: metadata, definitions, QoS, every message
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    tmeta = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(sent) <= set(tmeta) and OTHER not in tmeta
    assert tmeta[IMU]["topic_metadata"]["type"] == "sensor_msgs/msg/Imu"
    # RIHS01 hash equals what rclpy reports for the probe's publisher
    [info] = [i for i in probe.node.get_publishers_info_by_topic(IMU) if i.node_name == "probe"]
    assert tmeta[IMU]["topic_metadata"]["type_description_hash"] == str(info.topic_type_hash)
    qos_imu = tmeta[IMU]["topic_metadata"]["offered_qos_profiles"]
    qos_extra = tmeta[EXTRA]["topic_metadata"]["offered_qos_profiles"]
    assert [q["reliability"] for q in qos_imu] == ["reliable"] and qos_imu[0]["durability"] == "volatile"
    assert [q["reliability"] for q in qos_extra] == ["best_effort"]

    got: dict[str, list] = {t: [] for t in sent}
    with Reader(bag) as reader:
        for conn, _t, data in reader.messages():
            if conn.topic in got:
                got[conn.topic].append(bagio.deserialize(data, conn.msgtype))
    for t in sent:
        assert len(got[t]) == tmeta[t]["message_count"] >= 20
    for m in got[IMU]:
        kk = m.header.stamp.sec * 50 + m.header.stamp.nanosec // 20_000_000
        ref = sent[IMU][kk]
        assert m.header.frame_id == "imu_link"
        assert (m.angular_velocity.x, m.linear_acceleration.y) == (ref.angular_velocity.x, ref.linear_acceleration.y)
        assert list(m.angular_velocity_covariance) == list(ref.angular_velocity_covariance)
    for m in got[CMD]:
        kk = m.header.stamp.sec * 50 + m.header.stamp.nanosec // 20_000_000
        assert list(m.name) == list(sent[CMD][kk].name) and list(m.position) == list(sent[CMD][kk].position)

    # --- independent reader: mcap + mcap-ros2-support decodes every message
    n_decoded: dict[str, int] = {}
    with open(bagio.mcap_files(bag)[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        chans = {c.topic: c for c in summary.channels.values()}
        assert "reliable" in chans[IMU].metadata["offered_qos_profiles"]
        assert "best_effort" in chans[EXTRA].metadata["offered_qos_profiles"]
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            n_decoded[channel.topic] = n_decoded.get(channel.topic, 0) + 1
            # publish_time = DDS send time, log_time = reception: same wall clock, sent first
            assert 0 < message.log_time - message.publish_time < 10_000_000_000
            assert schema.encoding == "ros2msg"
            if channel.topic == EXTRA:
                kk = round(decoded.vector.x)
                assert (decoded.vector.y, decoded.vector.z) == (2 * kk, 3 * kk)
            if channel.topic == "/clock":
                assert decoded.clock.sec * 1_000_000_000 + decoded.clock.nanosec > 0
    assert n_decoded == {t: c["message_count"] for t, c in tmeta.items()}


def test_sigkill_keeps_data_up_to_last_flush(procs, probe, tmp_path):
    bag = tmp_path / "killed"
    rec = procs.node("heli_bringup", "recorder", "-p", f"output:={bag}", "-p", "flush_period:=0.2")
    diags = probe.collect(DiagnosticArray, "/diagnostics")
    pub = probe.publisher(Imu, IMU)
    k = 0

    def publish_until(n: int):
        def _f() -> bool:
            nonlocal k
            k += 1
            pub.publish(_imu(k))
            return _recorder_counts(diags, probe.lock).get(IMU, 0) >= n

        return _f

    wait_for(publish_until(30), 30.0, "30 recorded imu samples", poll=0.02)
    reported = _recorder_counts(diags, probe.lock)[IMU]
    n_diag = len(diags)
    # the next recorder diagnostics come >= 1 s later: several 0.2 s flushes in between
    wait_for(lambda: (pub.publish(_imu(k + 1000)) or len(diags) > n_diag + 1), 10.0, "two more recorder diagnostics")
    rec.signal(signal.SIGKILL)
    rec.wait(10.0)
    assert not (bag / "metadata.yaml").exists()
    msgs = [bagio.deserialize(d, t) for top, t, _log, _pub, d in bagio.iter_raw(bag) if top == IMU]
    assert len(msgs) >= reported
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs]
    assert stamps[:reported] == sorted(stamps[:reported])  # in publish order, complete prefix
    assert all(m.linear_acceleration.z == 9.81 for m in msgs)
