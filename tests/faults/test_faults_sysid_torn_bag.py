"""Issue 21 item 8: sysid on a torn bag (main a205a20: an MCAP cut to a third of its bytes was
fitted with rc 0 and not a word). The bag is recorded by a real lockstep graph run (launch_rig,
a 20 s multisine excitation on fig. 4.13's references, as the sysid README records one) and
cut on disk with truncate(2).

- the whole bag: all its samples used of the count metadata.yaml lists, not torn;
- cut to a third: refused, exit 2, one line naming it torn, the data used against the data
  promised and the minimum (heli_sysid.bags.MIN_COVERAGE), nothing written;
- cut to three quarters (above the minimum): fitted, the console and report.md say how much was
  used and that the bag is TORN.
"""

from __future__ import annotations

import os
import shutil

import pytest

from harness import executable, wait_for
from heli_model_sim.model_params import default_model_file
from heli_sysid import bags, cli

pytestmark = pytest.mark.slow


def cut(bag, dst, fraction: float):
    """A copy of ``bag`` whose .mcap keeps the first ``fraction`` of its bytes."""
    shutil.copytree(bag, dst)
    mcap = dst / "bag.mcap"
    os.truncate(mcap, int(mcap.stat().st_size * fraction))
    return dst


def test_sysid_on_a_torn_bag_of_a_real_run(procs, tmp_path, capsys):
    out = tmp_path / "run"
    lr = procs.start("launch_rig", [executable("heli_bringup", "launch_rig"), "--duration", "20", "--excitation", "multisine",
                                    "--profile", "fig_4_13", "--set", "pid:excitation.channels:=all",
                                    # chunks of 0.1 wall s: a lockstep run goes up to ~29x here, and at the recorder's
                                    # 0.5 s a 20 s run is two chunks, whose first third of the bytes holds a few samples
                                    "--set", "recorder:flush_period:=0.1", "--out", out, "--no-review",
                                    "--cpu-latency-us", "-1"])
    wait_for(lambda: not lr.alive(), 240.0, "launch_rig to finish", poll=0.2)
    assert lr.popen.returncode == 0, lr.log()[-4000:]
    bag = out / "bag"

    third = cut(bag, tmp_path / "third", 1 / 3)
    rep = tmp_path / "out_third"
    rc = cli.main(["--bag", str(third), "--model-file", str(default_model_file()), "--out", str(rep), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f"sysid: error: {third}: torn, "), err
    assert "usable of the 1001 (20.0 s) metadata.yaml lists" in err[0], err
    assert f"below sysid's minimum of {100 * bags.MIN_COVERAGE:.0f} % (README 'Data used'): bag.mcap cut at byte " in err[0], err
    assert not rep.exists()

    whole = bags.load(bag)
    assert whole.meta["torn"] == "" and whole.meta["promised_samples"] == 1001 and whole.meta["coverage"] >= 0.99, whole.meta
    assert whole.meta["planned_s"] == 20.0

    most = cut(bag, tmp_path / "most", 3 / 4)
    rec = bags.load(most)
    assert bags.MIN_COVERAGE <= rec.meta["coverage"] < 0.99 and rec.meta["torn"], rec.meta
    rep = tmp_path / "out_most"
    rc = cli.main(["--bag", str(most), "--model-file", str(default_model_file()), "--out", str(rep), "--no-progress",
                   "--fit", "inertia_cg.2", "--max-nfev", "1"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert f"sysid: {most}: {rec.meta['samples']} samples" in err and "; TORN: bag.mcap cut at byte" in err, err
    assert f"sysid: warning: {most} is torn, fitted on its readable part only" in err
    md = (rep / "report.md").read_text()
    assert f"- {most}: {rec.meta['samples']} samples" in md and "TORN: bag.mcap cut at byte" in md
