"""launch_rig helpers: --check (a failed review check fails the run; the main job runs with it), the live view URL."""

from __future__ import annotations

from heli_bringup.launcher import review_failure


def test_every_check_passed_is_no_failure() -> None:
    assert review_failure({"bag readable": True, "zero missed samples": True}) == ""


def test_failed_checks_are_named() -> None:
    why = review_failure({"bag readable": True, "every step: abs(e_ss) < 1.0 deg": False, "zero missed samples": False})
    assert why == "review checks failed: every step: abs(e_ss) < 1.0 deg, zero missed samples"


def test_a_review_without_checks_fails() -> None:
    assert review_failure({}) == "review ran no check"


def test_live_url_from_the_params_file_and_the_overrides(tmp_path) -> None:
    from heli_bringup.launcher import NodeSpec, live_url

    f = tmp_path / "live_view.yaml"
    f.write_text("/**:\n  ros__parameters:\n    host: 127.0.0.1\n    port: 9001\n")
    spec = NodeSpec("live_view", "heli_bringup", "live_view", [f])
    assert live_url(spec) == "ws://127.0.0.1:9001"
    spec.params["port"] = "9100"  # --set live_view:port:=9100
    assert live_url(spec) == "ws://127.0.0.1:9100"
