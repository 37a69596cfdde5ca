"""launch_rig helpers: --check (a failed review check fails the run; the main job runs with it), the live view URL."""

from __future__ import annotations

import pytest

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


RECORDER_LOG = """recorder --ros-args -r __node:=recorder
[INFO] [1766550000.100000000] [heli.recorder]: recording to /tmp/run/bag
[ERROR] [1766550003.200000000] [heli.recorder]: file size limit reached (EFBIG: File too large) writing /tmp/run/bag/bag.mcap: \
recording stopped; the 5210 messages flushed before are kept
[recorder] bag cut at its last flush (file size limit reached (EFBIG: File too large) ...): /tmp/run/bag (5210 messages)
"""


def test_the_cause_is_the_last_error_line_of_the_log() -> None:
    from heli_bringup.launcher import log_cause

    assert log_cause(RECORDER_LOG).startswith("file size limit reached (EFBIG: File too large) writing /tmp/run/bag/bag.mcap")
    assert log_cause("[FATAL] [1.0] [heli.x]: gone\n[INFO] [2.0] [heli.x]: bye\n") == "gone"
    assert log_cause("Traceback (most recent call last):\n  File \"x\", line 1\nOSError: [Errno 5] boom\n") == "OSError: [Errno 5] boom"
    assert log_cause("[INFO] [1.0] [heli.x]: up\n") == ""


@pytest.mark.node
def test_a_child_that_exits_on_its_error_is_named_with_it_in_the_first_line(tmp_path) -> None:
    """The launcher's one-line failure when it sees the child gone (before or without its ERROR
    status): the child's own ERROR line is in it, not only in the log tail after it (a full disk
    under the recorder: the FAILED line lacked EFBIG in some fresh-clone CI runs)."""
    import subprocess
    import sys

    from heli_bringup.launcher import NodeSpec, Running, _dead

    log = tmp_path / "recorder.log"
    code = f"import sys; sys.stderr.write({RECORDER_LOG!r}); sys.exit(3)"
    with open(log, "wb") as f:
        p = subprocess.Popen([sys.executable, "-c", code], stdout=f, stderr=subprocess.STDOUT)
    assert p.wait(30.0) == 3
    first = _dead([Running(NodeSpec("recorder", "heli_bringup", "recorder"), p, log)]).splitlines()[0]
    assert first.startswith("node recorder (heli_bringup/recorder) died with exit code 3: file size limit reached "
                            "(EFBIG: File too large) writing /tmp/run/bag/bag.mcap"), first


def test_hardware_runs_start_the_stream_once_its_readers_listen(tmp_path) -> None:
    """launch_rig's hardware graphs: the interface holds its stream (and the arm) until cekf and the
    recorder (and hil_node) are matched on imu/data_raw, the recorder (and cekf's aiding) on
    joint_states; hil_node takes samples once the recorder is matched on its truth topics."""
    from heli_bringup.launcher import graph, parse

    def params(*argv: str) -> dict[str, dict[str, str]]:
        nodes, src = graph(parse(list(argv)), tmp_path / "bag")
        return {n.name: n.params for n in [*nodes, src]}

    hw = params("--hardware")["interface"]
    assert (hw["start_subscribers"], hw["board.arm_on_start"]) == ("2", "true") and "start_joint_subscribers" not in hw
    hil = params("--hil", "--joints")
    assert (hil["interface"]["start_subscribers"], hil["interface"]["start_joint_subscribers"]) == ("3", "1")
    assert hil["hil"]["start_truth_subscribers"] == "1"
    assert params("--hardware", "--joint-aiding")["interface"]["start_joint_subscribers"] == "2"
    assert params("--joints")["plant"]["start_joint_subscribers"] == "1"  # simulation: as before
    rig = params("--hardware", "--part", "rig", "--startup-timeout", "90")["interface"]
    assert rig["start_timeout_s"] == "90.0"  # a half: the other half's readers come with its start-up
