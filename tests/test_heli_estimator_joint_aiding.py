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
