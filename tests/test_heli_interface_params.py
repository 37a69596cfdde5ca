"""interface_node parameters (issue 11 item 6): finite published ranges on every numeric
parameter, validated strings (separator, frame_id), values that would break the node or the
wire rejected with a reason (node keeps running), and the live ones acting live."""

from __future__ import annotations

import math
import subprocess
import time

import pytest
from faults.interface_rig import NODE, first_neutral_after, go_live, interface_on_pty
from rcl_interfaces.srv import DescribeParameters

from harness import executable, ros_env, wait_for
from heli_interface.interface_node import _specs
from heli_msgs_py import actuator_limits
from heli_msgs_py.params import is_numeric, missing_ranges

pytestmark = pytest.mark.node
BIG = "x" * 100_000

BAD = {
    "serial.separator": ["\n", "\r", ";\n", "abcd", "1", ".", "é", BIG],
    "frame_id": ["", "/imu_link", "imu link", BIG],
    "rate_hz": [1e308, 0.0, -50.0, math.nan, math.inf],
    "diagnostics_period_s": [1e308, 0.0, math.inf],
    "diagnostics_period": [1e308, 0.0, math.inf],
    "failsafe.timeout_samples": [1, 0, 10**6],
    "command.stamp_max_age_s": [1e308, 0.0, -1.0],
    "command.stamp_max_lead_s": [1e308, -0.1],
    "esc.arm_s": [1e308, -1.0],
    "esc.ramp_per_s": [1e308, 0.0],
    "linear_acceleration_stddev": [1e308, -1.0],
    "lateral_servo.pulse_min_us": [1e308, -math.inf, 0.0],
    "lateral_servo.pca9685_channel": [16, 4],  # out of range; taken by the ESC
    "esc.pulse_max_us": [1e308],
    "esc.idle_throttle": [0.9],  # above esc.run_throttle
    "actuator_limits_file": ["/tmp/other.yaml"],  # read-only: one travel for plant and interface
    "calibration_file": [BIG, "/nonexistent.yaml"],
}


def test_every_numeric_interface_parameter_has_a_finite_range():
    specs = _specs()
    assert missing_ranges(specs) == []
    assert sum(is_numeric(p) for p in specs) >= 25  # (a spec list that lost its numbers would pass vacuously)


def test_bad_parameter_on_the_command_line_exits_2_with_the_reason(tmp_path):
    for args, why in [(["failsafe.timeout_samples:=1"], "timeout_samples"), (['serial.separator:="\\n"'], "serial.separator"),
                      (["backend.type:=can_bus"], "backend.type: must be one of"),
                      (["backend:=i2c"], "parameter 'backend' was removed: use backend.type")]:
        p = subprocess.run(
            [executable("heli_interface", "interface_node"), "--ros-args", "-p", f"serial.port:={tmp_path / 'none'}",
             *(x for a in args for x in ("-p", a))],
            env=ros_env(0), capture_output=True, text=True, timeout=60,
        )
        out = p.stdout + p.stderr
        assert p.returncode == 2 and why in out and "Traceback" not in out, out


def test_bad_values_rejected_ranges_published_and_live_parameters_act(procs, probe, tmp_path):
    # diagnostics_period_s: the interface's name before issue 26, accepted (with a warning) as diagnostics_period
    with interface_on_pty(procs, probe, tmp_path, "esc.arm_s:=0.0", "diagnostics_period_s:=0.9") as rig:
        _, dev, st, diags, _, node = rig
        go_live(dev, diags, probe)
        # 0. the servo travel is the actuator limits file the plant uses (one source)
        lim = actuator_limits.load().as_dict()
        want = " ".join(f"{c}=[{lo:g},{hi:g}]" for c, (lo, hi) in lim.items())
        assert diags.wait(": fail-safe", lambda lv, m, v: "u_limits" in v, 5, "u_limits")[2]["u_limits"] == want
        # 1. every bad value is rejected with a reason, nothing changes, the node keeps running
        for name, values in BAD.items():
            for v in values:
                (res,) = probe.set_parameters(NODE, {name: v})
                assert not res.successful and res.reason, (name, v if len(str(v)) < 20 else "<long>")
        assert node.alive()
        got = probe.get_parameters(NODE, ["serial.separator", "frame_id", "rate_hz", "failsafe.timeout_samples", "diagnostics_period"])
        assert got == {"serial.separator": "", "frame_id": "imu_link", "rate_hz": 50.0, "failsafe.timeout_samples": 5,
                       "diagnostics_period": 0.9}
        # 2. the ranges are published in the descriptors
        req = DescribeParameters.Request(names=["rate_hz", "failsafe.timeout_samples", "esc.arm_s", "serial.baud"])
        desc = {d.name: d for d in probe.call(DescribeParameters, f"{NODE}/describe_parameters", req).descriptors}
        r = desc["rate_hz"].floating_point_range[0]
        assert (r.from_value, r.to_value) == (1.0, 500.0)
        r = desc["failsafe.timeout_samples"].integer_range[0]
        assert (r.from_value, r.to_value) == (2, 50)
        assert desc["esc.arm_s"].floating_point_range[0].to_value == 30.0 and desc["serial.baud"].read_only

        # 3. live: diagnostics period
        n0 = len(diags.msgs)
        t0 = time.monotonic()
        assert probe.set_parameters(NODE, {"diagnostics_period": 0.1})[0].successful
        wait_for(lambda: len(diags.msgs) >= n0 + 8, 5, "8 diagnostics at 10 Hz")
        assert time.monotonic() - t0 < 2.5  # at 1 Hz they would take 8 s

        # live: separator on the wire
        assert probe.set_parameters(NODE, {"serial.separator": ","})[0].successful
        wait_for(lambda: dev.lines()[-1][1].count(",") == 4, 5, "comma-separated command lines")
        assert probe.set_parameters(NODE, {"serial.separator": ""})[0].successful
        go_live(dev, diags, probe, after=len(dev.lines()))

        # live: rate_hz and failsafe.timeout_samples set the fail-safe timeout (25 Hz x 10 = 400 ms)
        assert probe.set_parameters(NODE, {"rate_hz": 25.0, "failsafe.timeout_samples": 10})[0].successful
        diags.wait(": fail-safe", lambda lv, m, v: float(v["timeout_ms"]) == 400.0, 5, "timeout_ms 400 in /diagnostics")
        st.set("silent")
        hit = wait_for(lambda: first_neutral_after(dev, st.last_valid_ns), 5, "the neutral line")
        lat = (hit[0] - st.last_valid_ns) / 1e6
        print(f"fail-safe after {lat:.1f} ms with rate_hz 25, timeout_samples 10")
        assert 395.0 <= lat <= 400.0 + 150.0
