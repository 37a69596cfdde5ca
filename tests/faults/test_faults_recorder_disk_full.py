"""Issue 11 item 9, a full disk under the recorder (main 5c779a6: "note: recorder exited with
1", then a traceback in the review).

How the disk fills: RLIMIT_FSIZE on the recorder's process (``ulimit -f`` in the shell that
execs it), so its bag file cannot grow past a limit and every write beyond it fails with
EFBIG -- the same OSError path as ENOSPC on a full disk. Chosen over a small loop-mounted or
tmpfs file system because it needs no root, no mount and nothing to clean up if the test
dies, and it limits only the processes under test, never the machine's disks."""

from __future__ import annotations

import pytest
from mcap.reader import make_reader
from recorder_probe import RecorderDiag, health, start_recorder, stream

from harness import executable, wait_for
from heli_bringup import bagio, review

pytestmark = pytest.mark.node

PID_STATE = "/heli/pid_state"
EXIT_WRITE_FAILED = 3


def ulimit(kib: int) -> list[str]:
    """Command prefix: a shell that limits the file size to ``kib`` KiB, then execs the rest."""
    return ["bash", "-c", f'ulimit -f {kib} && exec "$0" "$@"']


def test_full_disk_stops_the_recorder_cleanly_and_keeps_what_was_flushed(procs, probe, tmp_path):
    bag = tmp_path / "bag"
    diag = RecorderDiag(probe)
    rec = start_recorder(procs, bag, wrap=ulimit(2048))
    wait_for(diag.latest, 30.0, "the recorder's first /diagnostics")
    # ~35 kB messages at 100 Hz: the 2 MiB limit is reached within a second
    src = stream(procs, "source", "--n", "3000", "--rate", "100", "--topics", "pid_state", "--positions", "2000")
    rc = wait_for(lambda: rec.popen.poll(), 60.0, "the recorder to stop on the full disk", poll=0.05)
    assert rc == EXIT_WRITE_FAILED, rec.log()
    log = rec.log()
    assert "Traceback" not in log, log
    [line] = [x for x in log.splitlines() if "recording stopped" in x]
    assert "[ERROR]" in line and "file size limit reached (EFBIG: File too large) writing " in line and str(bag) in line
    h = health(bag)
    assert h["write_error"].startswith("file size limit reached (EFBIG") and h["closed"] is False
    flushed = h["flushed"].get(PID_STATE, 0)
    assert flushed > 0
    bagio.finish_after_recorder(bag)  # what launch_rig does once the recorder is gone (no-op if it closed it)
    with open(bagio.mcap_files(bag)[0], "rb") as f:
        n = sum(1 for _s, ch, _m in make_reader(f).iter_messages() if ch.topic == PID_STATE)
    assert n == flushed  # every flushed message kept
    res = review.review(bag, tmp_path / "report", progress=False)
    assert res["checks"]["bag closed by the recorder"] is False
    assert "file size limit reached" in res["reasons"]["bag closed by the recorder"]
    procs.stop(src)


@pytest.mark.slow
def test_full_disk_stops_the_whole_run_with_a_clear_error(procs, tmp_path):
    """launch_rig with its graph under the file size limit: the recorder's bag fills it, the
    run stops (rc 1) saying why, every node is stopped, the review fails with the reason."""
    out = tmp_path / "run"
    lr = procs.start("launch_rig", [*ulimit(3072), executable("heli_bringup", "launch_rig"), "--duration", "600", "--out", out])
    wait_for(lambda: not lr.alive(), 300.0, "launch_rig to stop", poll=0.2)
    log = lr.log()
    assert lr.popen.returncode == 1, log[-4000:]
    # the launcher names the recorder and the cause (from its ERROR status or its exit), one line
    [failed] = [x for x in log.splitlines() if x.startswith("[launch_rig] FAILED:")]
    assert "recorder" in failed and "file size limit reached (EFBIG: File too large)" in failed, failed
    assert f"exit code {EXIT_WRITE_FAILED}" in log and "Traceback" not in log
    assert "[review] FAIL  bag closed by the recorder: recorder: file size limit reached" in log
    assert "[review] FAIL  run covers its planned duration: run cut short" in log
    for f in (out / "logs").iterdir():
        assert "Traceback" not in f.read_text(errors="replace"), f
    assert (out / "report" / "summary.md").stat().st_size > 0
