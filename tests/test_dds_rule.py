"""The DDS rule (loopback-only discovery, a domain of the session) holds in every pytest session,
however it is started: the repository's root conftest.py sets it before any test module runs,
also for `colcon test`, which runs pytest in each package's directory with the caller's environment."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from harness import ROOT

pytestmark = pytest.mark.node  # child pythons in bare environments

ROOT_CONFTEST = ROOT / "conftest.py"
PACKAGE_DIRS = [*sorted(p.parent for p in (ROOT / "src").glob("*/package.xml")), ROOT / "tests"]


def _bare_env() -> dict[str, str]:
    """The caller's environment without any ROS DDS setting (a shell without scripts/env.sh)."""
    return {k: v for k, v in os.environ.items()
            if k not in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "HELI_TEST_DOMAIN_ID", "PYTEST_ADDOPTS")}


def test_this_session_runs_under_the_rule(pytestconfig):
    loaded = {Path(getattr(p, "__file__", "") or "").resolve() for p in pytestconfig.pluginmanager.get_plugins()}
    assert ROOT_CONFTEST in loaded
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 1 <= int(os.environ["ROS_DOMAIN_ID"]) <= 100
    assert os.environ["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"


def test_root_conftest_sets_the_rule_in_a_bare_environment():
    code = ("import os, runpy; runpy.run_path('conftest.py'); "
            "print(os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'], os.environ['ROS_DOMAIN_ID'])")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_bare_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    rng, dom = r.stdout.split()
    assert rng == "LOCALHOST" and 1 <= int(dom) <= 100
    env = {**_bare_env(), "HELI_TEST_DOMAIN_ID": "77"}
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert r.stdout.split() == ["LOCALHOST", "77"], r.stderr


@pytest.mark.parametrize("pkg_dir", PACKAGE_DIRS, ids=[p.name for p in PACKAGE_DIRS])
def test_pytest_in_a_package_directory_loads_the_root_conftest(pkg_dir):
    """What `colcon test` runs: pytest with the package directory as cwd."""
    r = subprocess.run([sys.executable, "-m", "pytest", "--co", "-q", "-p", "no:cacheprovider", "--trace-config",
                        str(next(pkg_dir.glob("**/test_ruff.py")))],
                       cwd=pkg_dir, env=_bare_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert f"<module 'conftest' from '{ROOT_CONFTEST}'>" in r.stdout, r.stdout[-2000:]


_PUBLISH_ONCE = ("import rclpy; from std_msgs.msg import String; rclpy.init(); n = rclpy.create_node('heli_profile_probe'); "
                 "p = n.create_publisher(String, 'heli_profile_probe', 10); p.publish(String(data='x')); "
                 "n.destroy_node(); rclpy.shutdown(); print('published')")


def _publish_once(profiles: Path | None) -> subprocess.CompletedProcess:
    from heli_msgs_py import dds

    env = dds.ros_env(int(os.environ["ROS_DOMAIN_ID"]))
    if profiles is not None:
        env[dds.PROFILES_ENV] = str(profiles)
    return subprocess.run([sys.executable, "-c", _PUBLISH_ONCE], env=env, capture_output=True, text=True, timeout=60)


def test_fast_dds_loads_the_projects_profile_file_without_an_xml_error(tmp_path):
    """Fast DDS itself reads heli_msgs_py's fastdds_profiles.xml (FASTRTPS_DEFAULT_PROFILES_FILE, set for every
    rig process): a real rclpy publisher prints no XMLPARSER / XML error. The control: the same file with a
    misspelt element makes Fast DDS print one (and the process still runs, which is why the output is checked)."""
    from heli_msgs_py import dds

    good = _publish_once(None)
    out = good.stdout + good.stderr  # Fast DDS logs to stdout
    assert good.returncode == 0 and "published" in good.stdout, out
    assert "XMLPARSER" not in out and "Error" not in out, out
    bad = tmp_path / "profiles.xml"
    bad.write_text(dds.profiles_file().read_text().replace("nackSupressionDuration", "nackSuppressionDurationX"))
    broken = _publish_once(bad)
    assert "XMLPARSER" in broken.stdout + broken.stderr, (broken.returncode, broken.stdout, broken.stderr)
