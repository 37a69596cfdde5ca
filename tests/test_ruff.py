"""The package's lint test (ament_flake8's role): ruff over every Python file of this package."""

from pathlib import Path

import pytest

from heli_msgs_py.lint import ruff_errors

pytestmark = pytest.mark.node  # starts ruff


def test_ruff_clean():
    errors = ruff_errors(Path(__file__).resolve().parent)  # tests/ (heli_system_tests)
    assert not errors, "\n".join(errors)
