"""`colcon test` runs this workspace's pytest suites (the pinned colcon in .venv, for real):
colcon finds every package from the root, picks pytest from each setup.py, and reads colcon.meta.
Results and logs go to tmp_path (``--test-result-base``, ``--log-base``)."""

from __future__ import annotations

import ast
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from harness import ROOT

pytestmark = pytest.mark.node  # runs colcon

PACKAGES = sorted([*(p.parent.name for p in (ROOT / "src").glob("*/package.xml")), "heli_system_tests"])
SETUP_FILES = [*sorted((ROOT / "src").glob("*/setup.py")), ROOT / "tests" / "setup.py"]


def colcon(tmp_path: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run colcon from the root with its log under tmp_path."""
    return subprocess.run(["colcon", "--log-base", str(tmp_path / "log"), *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def junit_cases(result_base: Path, pkg: str) -> list[tuple[str, str]]:
    """(classname, name) of every testcase in colcon's junit file of ``pkg``."""
    root = ET.parse(result_base / pkg / "pytest.xml").getroot()
    return [(c.get("classname"), c.get("name")) for c in root.iter("testcase")]


def test_colcon_finds_every_package_from_the_root(tmp_path):
    r = colcon(tmp_path, "list", "--names-only")
    assert r.returncode == 0, r.stderr
    assert sorted(r.stdout.split()) == PACKAGES
    r = colcon(tmp_path, "list", "--base-paths", "src", "tests")  # scripts/setup.sh's build
    assert sorted(line.split()[0] for line in r.stdout.splitlines()) == PACKAGES
    assert all("(ros.ament_python)" in line for line in r.stdout.splitlines())


def test_every_setup_py_declares_pytest_and_colcon_meta_pins_it():
    for f in SETUP_FILES:
        call = next(n for n in ast.walk(ast.parse(f.read_text())) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
        kw = {k.arg: ast.literal_eval(k.value) for k in call.keywords if k.arg in ("tests_require", "extras_require")}
        assert "pytest" in kw.get("tests_require", []) and "pytest" in kw.get("extras_require", {}).get("test", []), f
    meta = yaml.safe_load((ROOT / "colcon.meta").read_text())
    assert sorted(meta["names"]) == PACKAGES
    assert all(v["python-testing"] == "pytest" for v in meta["names"].values())


def test_colcon_test_picks_pytest_from_setup_py(tmp_path):
    """Without colcon.meta (``--metas`` empty) colcon must choose pytest from setup.py alone."""
    res = tmp_path / "results"
    r = colcon(tmp_path, "test", "--packages-select", "heli_msgs_py", "--metas", "--test-result-base", str(res),
               "--pytest-args", "-k", "test_ruff_clean")
    assert r.returncode == 0, r.stdout + r.stderr
    assert junit_cases(res, "heli_msgs_py") == [("heli_msgs_py.src.heli_msgs_py.test.test_ruff", "test_ruff_clean")]
    r = colcon(tmp_path, "test-result", "--test-result-base", str(res))
    assert r.returncode == 0 and "1 test, 0 errors, 0 failures" in r.stdout, r.stdout


def test_colcon_test_runs_the_system_tests_with_the_repo_config(tmp_path):
    """tests/ as heli_system_tests: pytest from tests/ finds the root pyproject.toml (importlib mode,
    pythonpath = tests for harness) and conftest.py; colcon.meta's pytest_args reach it."""
    res = tmp_path / "results"
    r = colcon(tmp_path, "test", "--packages-select", "heli_system_tests", "--test-result-base", str(res),
               "--pytest-args", "-k", "test_import_scan_sees_lazy_and_nested_imports", "--event-handlers", "console_direct+")
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr
    only = ("heli_system_tests.tests.test_manifests", "test_import_scan_sees_lazy_and_nested_imports")
    assert junit_cases(res, "heli_system_tests") == [only]
    assert "configfile: pyproject.toml" in r.stdout and f"rootdir: {ROOT}" in r.stdout
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in r.stdout  # tests/conftest.py's report header
    assert "slowest 10 durations" in r.stdout  # colcon.meta: heli_system_tests pytest-args --durations=10
