"""interface_node with backend i2c on the register-level fake bus (no hardware)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from faults.interface_rig import NODE
from sensor_msgs.msg import Imu, MagneticField

from harness import wait_for
from heli_msgs_py import topics
from heli_msgs_py.convert import imu_to_numpy, mag_to_numpy
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.units import G0

pytestmark = pytest.mark.node


def test_i2c_backend_node_publishes_si_from_register_reads(procs, probe):
    imus = probe.collect(Imu, topics.IMU_RAW)
    mags = probe.collect(MagneticField, topics.MAG)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    procs.node(
        "heli_interface",
        "interface_node",
        "-p",
        "backend.type:=i2c",
        "-p",
        "i2c.bus:=fake",
        "-p",
        "i2c.block_read:=false",
        "-p",
        "diagnostics_period_s:=0.25",
    )
    wait_for(lambda: len(imus) >= 25 and len(mags) >= 25, 20, "25 samples over I2C")
    with probe.lock:
        got, gotm = list(imus[:25]), list(mags[:25])
    for m, mm in zip(got, gotm, strict=True):
        _, g, a = imu_to_numpy(m)
        assert abs(np.linalg.norm(a) - G0) < 0.06  # datasheet gain, +-0.5 count per axis
        assert np.linalg.norm(g) < 1.5  # the trajectory's rates, rad/s
        assert abs(np.linalg.norm(mag_to_numpy(mm)[1]) - 2.36e-5) < 2e-7

    def link():
        for arr in reversed(list(diags)):
            for st in arr.status:
                if st.name.endswith(": link"):
                    return values_of(st)
        return None

    v = wait_for(lambda: (x := link()) and int(x["samples_ok"]) > 0 and x, 10, "link diagnostics")
    assert v["backend"] == "i2c" and int(v.get("i2c_read_errors", 0)) == 0

    # rate_hz acts live on the read timer (50 -> 10 Hz)
    assert probe.set_parameters(NODE, {"rate_hz": 10.0})[0].successful
    n0, t0 = len(imus), time.monotonic()
    wait_for(lambda: time.monotonic() - t0 >= 2.0, 5, "2 s of samples")
    rate = (len(imus) - n0) / (time.monotonic() - t0)
    assert 5.0 <= rate <= 13.0, f"{rate:.1f} Hz after rate_hz 10"
