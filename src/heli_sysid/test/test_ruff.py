"""The package's lint test (what ament_flake8 is to a ROS package): ruff, the project's linter,
with the root pyproject.toml configuration, over every Python file of this package."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # src/<pkg>


def test_ruff_clean():
    r = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--quiet", str(PACKAGE_DIR)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"ruff check {PACKAGE_DIR}:\n{r.stdout}{r.stderr}"
