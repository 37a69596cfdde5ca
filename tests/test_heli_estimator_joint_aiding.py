"""cekf_node with estimator.joint_aiding (issue 23) as a real process behind plant_node's pots: the
joint_states of each sample's stamp aid the eskf (counted), and the node says so in /diagnostics."""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped

from harness import wait_for
from heli_msgs_py import topics
from heli_msgs_py.diagnostics import values_of

pytestmark = pytest.mark.node


def _estimator_values(diags: list) -> dict[str, str]:
    for arr in reversed(list(diags)):
        for st in arr.status:
            if "attitude estimator" in st.name:
                return values_of(st)
    return {}


def test_aided_samples_counted_and_reported(procs, probe):
    procs.node("heli_estimator", "cekf_node", "-p", "estimator.joint_aiding:=true", "-p", "diagnostics_period:=0.25", "-p",
               "alignment_samples:=100", "-p", "use_sim_time:=true")
    att = probe.collect(QuaternionStamped, topics.ATTITUDE)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    procs.node("heli_model_sim", "plant_node", "-p", "pacing:=realtime", "-p", "real_time_factor:=2.0", "-p", "joint_fields:=3",
               "-p", "hold_s:=1000.0", "-p", "initial_rpy:=[0.1, -0.05, 0.0]")  # held: no controller here
    wait_for(lambda: len(att) >= 200, 90, "200 attitude samples")
    v = wait_for(lambda: (d := _estimator_values(diags)) and int(d.get("joint_aided", 0)) > 100 and d, 60, "joint_aided > 100")
    assert v["estimator.joint_aiding"] == "True"
    # once joint_states is matched, every sample waits for its joints as for its mag: the misses of the
    # start (samples before the subscription matched) stop growing
    a0, m0 = int(v["joint_aided"]), int(v.get("joint_missing", 0))
    v2 = wait_for(lambda: (d := _estimator_values(diags)) and int(d.get("joint_aided", 0)) > a0 + 200 and d, 60, "200 more aided")
    assert int(v2.get("joint_missing", 0)) - m0 < 0.1 * (int(v2["joint_aided"]) - a0)
    assert int(v2.get("joint_yaw_aided", 0)) > 200  # the plant's yaw pot too (joint_fields 3): the heading update
    assert v2["joint_aiding_axes"] == "tilt + heading"


def test_aiding_takes_the_mounting_rotation_of_its_parameters(procs, probe):
    """joints.mount_rpy on cekf_node (the `calibrate joints` file's): the aiding's board tilt is R_gimbal R_mount,
    so a 0.05 rad (2.9 deg) pitch mounting given to the estimator of a square board moves its aided pitch
    by about that much from the plant's truth. In eskf.level_reference's frame (z along gravity, as the joints')
    the aided estimate of a square board is the truth (within 0.1 deg): the 2.9 deg is the mount's alone. (In the
    default rig frame a held board reads identity whatever the mount: the frame is the board at the start.)"""
    import numpy as np

    from heli_msgs_py.quaternion import to_euler_zyx

    procs.node("heli_estimator", "cekf_node", "-p", "estimator.joint_aiding:=true", "-p", "alignment_samples:=50",
               "-p", "use_sim_time:=true", "-p", "joints.mount_rpy:=[0.0, 0.05, 0.0]", "-p", "eskf.level_reference:=true")
    att = probe.collect(QuaternionStamped, topics.ATTITUDE)
    gt = probe.collect(QuaternionStamped, topics.GROUND_TRUTH)
    procs.node("heli_model_sim", "plant_node", "-p", "pacing:=realtime", "-p", "real_time_factor:=2.0", "-p", "joint_fields:=3",
               "-p", "hold_s:=1000.0", "-p", "initial_rpy:=[0.1, -0.05, 0.0]")
    wait_for(lambda: len(att) >= 250, 90, "250 attitude samples")

    def stamp(m) -> int:
        return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec

    def pitch_diffs() -> list[float]:
        """Aided minus true pitch over the attitudes from the 200th on whose ground truth came (rad)."""
        with probe.lock:
            truth = {stamp(m): m.quaternion for m in gt}
            late = list(att)[200:]
        return [to_euler_zyx(np.array([m.quaternion.w, m.quaternion.x, m.quaternion.y, m.quaternion.z]))[1]
                - to_euler_zyx(np.array([q.w, q.x, q.y, q.z]))[1] for m in late if (q := truth.get(stamp(m))) is not None]

    # the probe's two subscriptions match on their own: wait for the truth of the late samples too
    d = wait_for(lambda: x if len(x := pitch_diffs()) >= 30 else None, 60, "30 late attitudes with their ground truth",
                 poll=0.1)
    assert 2.0 < abs(np.degrees(np.median(d))) < 3.5, np.degrees(np.median(d))


def test_aiding_on_without_pots_waits_for_nothing_and_keeps_the_mag(procs, probe):
    """estimator.joint_aiding on a rig without pots (no joint_states at all): no sample waits for joints, and
    the magnetometer is used as with the aiding off (before: every sample waited mag_wait for joints that never
    came and was then processed without its mag: mag_missing = samples, heading gravity-only)."""
    procs.node("heli_estimator", "cekf_node", "-p", "estimator.joint_aiding:=true", "-p", "diagnostics_period:=0.25", "-p",
               "alignment_samples:=50", "-p", "use_sim_time:=true")
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    procs.node("heli_model_sim", "plant_node", "-p", "pacing:=realtime", "-p", "real_time_factor:=2.0",
               "-p", "hold_s:=1000.0")  # joint_fields 0: no pots
    v = wait_for(lambda: (d := _estimator_values(diags)) and int(d.get("samples", 0)) > 300 and d, 90, "300 samples")
    assert int(v.get("joint_aided", 0)) == 0
    assert v["joint_aiding_axes"] == "tilt only"
    assert int(v.get("mag_missing", 0)) < 0.05 * int(v["samples"]), v.get("mag_missing")
    assert int(v.get("full", 0)) > 0.5 * int(v["samples"]), v.get("full")
