"""The unit tier runs no processes: the root conftest refuses a process start in a test without the
`node` marker (and marks the tests that use the `procs` fixture), so `scripts/test.sh --fast`
(-m "not node and not slow") cannot start one by accident."""

from __future__ import annotations

import subprocess

import pytest


def test_an_unmarked_test_cannot_start_a_process() -> None:
    with pytest.raises(AssertionError, match=r"starts a process .*without @pytest.mark.node"):
        subprocess.run(["true"], check=False)


@pytest.mark.node
def test_a_marked_test_may() -> None:
    assert subprocess.run(["true"], check=False).returncode == 0


def test_the_procs_fixture_marks_its_test(request: pytest.FixtureRequest) -> None:
    assert request.node.get_closest_marker("node") is None  # this one does not use procs
    items = [i for i in request.session.items if "procs" in getattr(i, "fixturenames", ())]
    assert all(i.get_closest_marker("node") is not None for i in items)
