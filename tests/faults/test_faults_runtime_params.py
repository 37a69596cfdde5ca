"""Issue 21 finding 1: the start-up set (docs/INTERFACES.md "Run-time parameter policy") is
refused at run time with a reason, and the node keeps running. Real pid_node / cekf_node
processes, /clock and their inputs from the test's probe (tests/loop_driver.py).

On main a205a20 ``SetParameters use_sim_time := false`` was accepted: pid_node then called its
attitude "1798060736 s old" and stopped its output for good; cekf_node reset on the time jump.
"""

from __future__ import annotations

import pytest
from faults.test_faults_loop_cekf import start_cekf
from faults.test_faults_loop_pid import start_pid
from loop_driver import AttitudeDriver, ImuDriver

from heli_msgs_py import diagnostics as diag

pytestmark = pytest.mark.node


def _refused(probe, node: str, change: dict, why: str) -> str:
    """Set ``change`` through the node's set_parameters service: refused, one line naming ``why``."""
    [res] = probe.set_parameters(node, change)
    name = next(iter(change))
    assert not res.successful, f"{node} accepted {change}"
    assert name in res.reason and why in res.reason and len(res.reason.splitlines()) == 1, res.reason
    return res.reason


def test_use_sim_time_is_refused_at_run_time_on_pid_and_the_loop_goes_on(procs, probe):
    node = start_pid(procs)
    loop = AttitudeDriver(probe)
    loop.ready()
    for _ in range(5):
        loop.sample()
    stale0 = loop.count("stale_attitude")  # (the warm-up's first attitude may be one)
    reason = _refused(probe, "/heli/pid", {"use_sim_time": False}, "start-up only")
    assert "--ros-args -p use_sim_time:=true" in reason  # says how to set it instead
    _refused(probe, "/heli/pid", {"controller.type": "lqr"}, "read-only")  # the role type: start-up set
    # the value it has is no change: a dump of the node loaded back passes
    assert probe.set_parameters("/heli/pid", {"use_sim_time": True})[0].successful
    assert probe.get_parameters("/heli/pid", ["use_sim_time", "controller.type"]) == {"use_sim_time": True, "controller.type": "pid"}
    for _ in range(20):
        loop.sample()  # every sample answered on sim time (a205a20: the output stopped for good)
    n = len(loop.answered())
    loop.wait_diag(lambda st: int(diag.values_of(st).get("samples", 0)) >= n, 10.0, "a status counting every sample")
    assert loop.count("stale_attitude") == stale0 and node.alive()


def test_use_sim_time_and_estimator_type_are_refused_at_run_time_on_cekf(procs, probe):
    node = start_cekf(procs)
    loop = ImuDriver(probe)
    loop.ready()
    for _ in range(5):
        loop.sample()
    _refused(probe, "/heli/cekf", {"use_sim_time": False}, "start-up only")
    _refused(probe, "/heli/cekf", {"estimator.type": "cekf"}, "read-only")  # a205a20: accepted, a new alignment
    assert probe.get_parameters("/heli/cekf", ["use_sim_time", "estimator.type"]) == {"use_sim_time": True, "estimator.type": "eskf"}
    for _ in range(20):
        loop.sample()
    n = len(loop.answered())
    st = loop.wait_diag(lambda st: int(diag.values_of(st).get("published", 0)) >= n, 10.0, "a status counting every sample")
    d = diag.values_of(st)
    assert d["time_jump"] == "0" and d["estimator.type"] == "eskf", d  # no reset (a205a20: "time_jump ... reset")
    assert node.alive()
