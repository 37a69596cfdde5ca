"""heli_bringup.error_watch: which /diagnostics ERROR episodes fail a launch_rig run, relative
to the loop's start (monotonic s) and the start-up grace."""

from __future__ import annotations

from heli_bringup.error_watch import STARTUP_ERROR_GRACE_S, ErrorEpisodes
from heli_bringup.recorder_health import ERROR, OK, WARN

T0 = 100.0  # loop start, monotonic s
G = STARTUP_ERROR_GRACE_S


def _feed(w: ErrorEpisodes, events: list[tuple[float, str, int, str]]) -> None:
    for ev in events:
        w.add(*ev)


def test_startup_error_that_clears_within_the_grace_is_not_reported() -> None:
    w = ErrorEpisodes()
    _feed(w, [(T0 - 2.0, "cekf: estimator", ERROR, "output stopped: 3 imu samples, none answered"),
              (T0 - 1.0, "cekf: estimator", ERROR, "output stopped: 5 imu samples, none answered"),
              (T0 + 0.9 * G, "cekf: estimator", OK, "running")])
    assert w.due(T0, T0 + 0.5 * G) == []
    assert not w.pending(T0, T0 + 0.95 * G)  # closed: the scenario's end need not wait
    assert w.due(T0, T0 + 3 * G) == []  # it cleared in time: never reported


def test_startup_error_that_clears_before_the_loop_is_not_reported() -> None:
    w = ErrorEpisodes()
    _feed(w, [(T0 - 3.0, "pid: controller", ERROR, "x"), (T0 - 2.0, "pid: controller", WARN, "waiting for attitude")])
    assert w.due(T0, T0 + 2 * G) == []


def test_startup_error_that_persists_is_reported_once_with_its_latest_message() -> None:
    w = ErrorEpisodes()
    name = "interface: link"
    _feed(w, [(T0 - 1.5, name, ERROR, "serial port /dev/ttyUSB9 missing"),
              (T0 + 1.0, name, ERROR, "serial port /dev/ttyUSB9 missing (reopen 3)")])
    assert w.pending(T0, T0 + 1.0)  # the scenario's end waits for the grace
    assert w.due(T0, T0 + G - 0.01) == []  # still within the grace
    got = w.due(T0, T0 + G)
    assert len(got) == 1, got
    assert got[0].startswith(f"{name} has been in ERROR since before the loop started (1.5 s before it)"), got
    assert got[0].endswith("serial port /dev/ttyUSB9 missing (reopen 3)"), got
    w.add(T0 + G + 1.0, name, ERROR, "still missing")
    assert w.due(T0, T0 + G + 2.0) == []  # once
    assert not w.pending(T0, T0 + G)


def test_startup_error_that_clears_after_the_grace_is_reported_even_if_asked_late() -> None:
    """The rule is judged on the history: ERROR still open at loop start + grace counts, even when
    the launcher's next look comes after the status cleared."""
    w = ErrorEpisodes()
    _feed(w, [(T0 - 1.0, "plant", ERROR, "commands stopped answering"), (T0 + G + 0.5, "plant", OK, "running")])
    got = w.due(T0, T0 + G + 1.0)
    assert len(got) == 1 and "since before the loop started" in got[0], got


def test_error_after_loop_start_is_reported_at_once_and_again_after_ok() -> None:
    w = ErrorEpisodes()
    name = "pid: controller"
    w.add(T0 + 1.0, name, ERROR, "attitude stale: output stopped")
    assert w.due(T0, T0 + 1.0) == [f"{name} reported ERROR: attitude stale: output stopped"]
    w.add(T0 + 1.5, name, ERROR, "attitude stale: output stopped (again)")
    assert w.due(T0, T0 + 1.5) == []  # same episode: once
    w.add(T0 + 2.0, name, OK, "running")
    w.add(T0 + 3.0, name, ERROR, "non-finite controller output x1")
    assert w.due(T0, T0 + 3.0) == [f"{name} reported ERROR: non-finite controller output x1"]  # a new episode


def test_startup_error_then_ok_then_error_after_start_is_reported_as_new() -> None:
    w = ErrorEpisodes()
    name = "cekf: estimator"
    _feed(w, [(T0 - 1.0, name, ERROR, "start-up"), (T0 + 0.5, name, OK, "running"), (T0 + 2.0, name, ERROR, "non-finite estimate")])
    assert w.due(T0, T0 + 2.0) == [f"{name} reported ERROR: non-finite estimate"]
    assert w.due(T0, T0 + 3 * G) == []  # the start-up episode cleared within the grace


def test_names_are_independent() -> None:
    w = ErrorEpisodes(grace_s=1.0)
    _feed(w, [(T0 - 1.0, "a", ERROR, "a bad"), (T0 - 1.0, "b", ERROR, "b bad"), (T0 + 0.5, "b", OK, "fine")])
    got = w.due(T0, T0 + 1.0)
    assert len(got) == 1 and got[0].startswith("a has been in ERROR since before the loop started"), got


def test_open_episodes_are_named_when_the_loop_never_starts() -> None:
    w = ErrorEpisodes()
    assert w.open_now() == ""
    _feed(w, [(T0 - 3.0, "interface: link", ERROR, "port /dev/ttyUSB9 not open"),
              (T0 - 2.0, "pid: controller", ERROR, "x"), (T0 - 1.0, "pid: controller", OK, "running")])
    assert w.open_now() == "; in ERROR now: interface: link: port /dev/ttyUSB9 not open"  # the closed one is not named
