"""The packages' lint check (what ament_flake8 is to a ROS package): ruff, the project's linter.

Each package's ``test/test_ruff.py`` calls :func:`ruff_errors` on its own directory, so
``colcon test`` lints every package alone. ruff finds the root pyproject.toml configuration
from the files' paths. No rclpy here.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def ruff_errors(package_dir: Path) -> list[str]:
    """ruff's findings over every Python file below ``package_dir``, one a line
    (``path:line:col: CODE message``); empty when the package is clean. A ruff failure
    without findings (bad configuration, ...) comes back as its message lines."""
    r = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--quiet", "--output-format", "concise",
                        str(package_dir)], capture_output=True, text=True, timeout=120)
    if r.returncode == 0:
        return []
    return (r.stdout + r.stderr).splitlines() or [f"ruff check {package_dir} exited with {r.returncode}"]
