"""heli_msgs_py.lint: the shared lint check reports each finding and nothing on clean code."""

from __future__ import annotations

import pytest

from heli_msgs_py.lint import ruff_errors

pytestmark = pytest.mark.node  # starts ruff (scripts/test.sh runs ruff before pytest in every tier)


def test_ruff_errors_lists_each_finding(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n\nx = 1\n")
    errors = ruff_errors(tmp_path)
    assert errors == [f"{bad}:1:8: F401 [*] `os` imported but unused"]


def test_ruff_errors_is_empty_on_clean_code(tmp_path):
    (tmp_path / "good.py").write_text("x = 1\n")
    assert ruff_errors(tmp_path) == []
