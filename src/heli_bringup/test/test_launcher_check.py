"""launch_rig --check: a failed review check fails the run (the main job runs with it)."""

from __future__ import annotations

from heli_bringup.launcher import review_failure


def test_every_check_passed_is_no_failure() -> None:
    assert review_failure({"bag readable": True, "zero missed samples": True}) == ""


def test_failed_checks_are_named() -> None:
    why = review_failure({"bag readable": True, "every step: abs(e_ss) < 1.0 deg": False, "zero missed samples": False})
    assert why == "review checks failed: every step: abs(e_ss) < 1.0 deg, zero missed samples"


def test_a_review_without_checks_fails() -> None:
    assert review_failure({}) == "review ran no check"
