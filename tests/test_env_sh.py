"""scripts/env.sh beside a ROS install: sourcing it again after an underlay's setup keeps the
underlay's PATH entry (the venv is not re-activated when it is the active one). A real bash."""

from __future__ import annotations

import subprocess

import pytest

from harness import ROOT

pytestmark = pytest.mark.node  # starts bash


def test_env_sh_sourced_twice_keeps_path_added_in_between(tmp_path):
    underlay = tmp_path / "underlay" / "bin"
    underlay.mkdir(parents=True)
    (underlay / "ros2").write_text("#!/bin/sh\necho underlay-ros2\n")
    (underlay / "ros2").chmod(0o755)
    script = f"""
set -e
cd {ROOT}
unset VIRTUAL_ENV _OLD_VIRTUAL_PATH
source scripts/env.sh
export PATH="{underlay}:$PATH"          # what an underlay's setup.bash does
source scripts/env.sh
echo "ros2=$(ros2)"
echo "python=$(command -v python)"
echo "venv=$VIRTUAL_ENV"
"""
    r = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=120,
                       env={"HOME": str(tmp_path), "PATH": "/usr/local/bin:/usr/bin:/bin", "ROS_DOMAIN_ID": "0"})
    assert r.returncode == 0, r.stdout + r.stderr
    out = dict(line.split("=", 1) for line in r.stdout.splitlines() if "=" in line)
    assert out["ros2"] == "underlay-ros2", r.stdout  # the underlay's bin/ is still on PATH
    assert out["python"] == str(ROOT / ".venv" / "bin" / "python") and out["venv"] == str(ROOT / ".venv")
