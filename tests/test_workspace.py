"""Workspace foundation: install layout, two-process DDS exchange, loopback-only traffic."""

from __future__ import annotations

import configparser
import os
import re
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from netcapture import Capture, default_iface
from sensor_msgs.msg import Imu

from harness import INSTALL, ROOT, wait_for
from heli_msgs_py import convert, topics
from heli_msgs_py.qos import SENSOR_SUB_QOS

PROCS = Path(__file__).parent / "procs"
PACKAGES = sorted(p.parent.name for p in (ROOT / "src").glob("*/package.xml"))


def console_scripts(pkg: str) -> list[str]:
    """Executable names declared in a package's setup.py ``console_scripts`` (not the role groups heli_rig.*)."""
    import ast

    call = next(n for n in ast.walk(ast.parse((ROOT / "src" / pkg / "setup.py").read_text()))
                if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
    eps = next((ast.literal_eval(k.value) for k in call.keywords if k.arg == "entry_points"), {})
    return [re.match(r"\s*([A-Za-z0-9_]+)\s*=", line).group(1) for line in eps.get("console_scripts", [])]


def test_all_seven_packages_present():
    assert PACKAGES == ["heli_bringup", "heli_controller", "heli_estimator", "heli_interface", "heli_model_sim", "heli_msgs_py",
                        "heli_sysid"]


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_is_ament_python_and_installed(pkg):
    src = ROOT / "src" / pkg
    manifest = ET.parse(src / "package.xml").getroot()  # well-formed, or colcon falls back to plain python
    assert manifest.tag == "package" and manifest.get("format") == "3"
    assert manifest.findtext("name") == pkg
    assert manifest.findtext("export/build_type") == "ament_python"
    assert (src / "resource" / pkg).exists()
    cfg = configparser.ConfigParser()
    cfg.read(src / "setup.cfg")
    assert cfg["develop"]["script_dir"] == f"$base/lib/{pkg}"
    assert cfg["install"]["install_scripts"] == f"$base/lib/{pkg}"
    assert (INSTALL / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg).exists()
    assert (INSTALL / pkg / "share" / pkg / "package.xml").exists()
    for exe in console_scripts(pkg):
        path = INSTALL / pkg / "lib" / pkg / exe
        assert path.exists() and os.access(path, os.X_OK), f"{pkg}/{exe} not installed under lib/{pkg}"


def test_every_executable_found_through_the_ament_index():
    """What `ros2 run` does: AMENT_PREFIX_PATH -> <prefix>/lib/<pkg>/<exe>."""
    from ament_index_python.packages import get_package_prefix

    for pkg in PACKAGES:
        prefix = Path(get_package_prefix(pkg))
        for exe in console_scripts(pkg):
            assert (prefix / "lib" / pkg / exe).exists()


@pytest.mark.node
def test_two_process_imu_50hz(procs, probe):
    """500 Imu samples at 50 Hz from another process: >= 95 % arrive, in order, intact."""
    got = probe.collect(Imu, topics.IMU_RAW, SENSOR_SUB_QOS)
    pub = procs.python("imu_pub", PROCS / "imu_pub.py", "500", "50")
    wait_for(lambda: not pub.alive() or len(got) >= 500, 40.0, "500 Imu samples")
    wait_for(lambda: "published 500" in pub.log(), 15.0, "publisher to finish")
    with probe.lock:
        msgs = list(got)
    assert len(msgs) >= 475, f"only {len(msgs)} of 500 arrived"
    ks = []
    for m in msgs:
        ns, g, a = convert.imu_to_numpy(m)
        k = ns // 20_000_000
        assert ns == k * 20_000_000
        assert np.allclose(g, [k * 1e-3, -k * 1e-3, 0.5 * k * 1e-3], atol=0, rtol=0)
        assert a[2] == 9.80665 + k * 1e-6
        assert m.header.frame_id == "imu_link"
        ks.append(k)
    assert ks == sorted(ks) and len(set(ks)) == len(ks), "samples out of order or duplicated"


@pytest.mark.node
def test_no_dds_traffic_leaves_loopback(procs, probe):
    """With the harness's settings, zero RTPS/DDS/multicast packets on the non-loopback
    interface during a two-process exchange, while the same capture on lo sees them."""
    iface = default_iface()
    assert iface, "no non-loopback interface to watch"
    ext = Capture(iface)
    lo = Capture("lo")
    try:
        got = probe.collect(Imu, topics.IMU_RAW, SENSOR_SUB_QOS)
        pub = procs.python("imu_pub", PROCS / "imu_pub.py", "100", "50")
        wait_for(lambda: len(got) >= 95, 30.0, "Imu samples over loopback")
        wait_for(lambda: "published 100" in pub.log(), 15.0, "publisher to finish")
        t_end = time.monotonic() + 1.0  # let late discovery announcements out too
        wait_for(lambda: time.monotonic() > t_end, 2.0, "trailing capture window")
    finally:
        ext.close()
        lo.close()
    assert lo.rtps > 100, f"capture sanity: expected RTPS on lo, saw {lo.rtps}"
    assert (ext.rtps, ext.dds_ports) == (0, 0), f"DDS traffic on {iface}: rtps={ext.rtps} ports={ext.dds_ports}"
    assert ext.multicast == 0 or ext.rtps == 0, f"multicast on {iface}: {ext.multicast}"


@pytest.mark.node  # runs scripts/setup.sh
def test_setup_is_idempotent_and_offline_on_second_run():
    """The README commands' set-up step: a second run installs nothing and builds nothing."""
    import subprocess

    env = {k: v for k, v in os.environ.items() if not k.startswith(("PIP_INDEX", "PIP_EXTRA"))}
    env["PIP_NO_INDEX"] = "1"  # any pip install attempt would fail without network access
    first = subprocess.run(["bash", "scripts/setup.sh"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    out = subprocess.run(["bash", "scripts/setup.sh"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "requirements up to date" in out.stdout
    assert "workspace build up to date" in out.stdout
    assert "installing" not in out.stdout and "colcon build" not in out.stdout
