"""Bags in and out: a synthetic run round-trips; bad bags give one-line errors and sysid writes nothing."""

from __future__ import annotations

import re

import numpy as np
import pytest

from heli_model_sim.model_params import default_model_file
from heli_msgs_py import topics as T
from heli_sysid import bags, cli
from heli_sysid.recording import Recording

A = T.absolute


def _rec(n: int = 300) -> Recording:
    rng = np.random.default_rng(0)
    t = np.arange(n) * 0.02
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    return Recording(t, np.tile([0.018315, 0.0, 0.0, 0.0], (n, 1)) + [0, 0.01, 0, 0] * rng.standard_normal((n, 1)),
                     0.01 * rng.standard_normal((n, 3)), q, q.copy())


def test_roundtrip(tmp_path):
    rec = _rec()
    back = bags.load(bags.write(rec, tmp_path / "b", t0_ns=5_000_000_000))
    assert np.allclose(back.u, rec.u) and np.allclose(back.gyro, rec.gyro) and np.allclose(back.attitude, rec.attitude)
    assert np.allclose(back.t, rec.t) and back.truth_q is not None


def _bad(tmp_path, kind: str):
    rec = _rec()
    if kind == "no_cmd":
        return bags.write(rec, tmp_path / kind, topics=(A(T.IMU_RAW), A(T.ATTITUDE))), "no /heli/actuator_cmd"
    if kind == "no_imu":
        return bags.write(rec, tmp_path / kind, topics=(A(T.ACTUATOR_CMD), A(T.ATTITUDE))), "no /heli/imu/data_raw (the gyro rates)"
    if kind == "no_att":
        return bags.write(rec, tmp_path / kind, topics=(A(T.ACTUATOR_CMD), A(T.IMU_RAW))), "no /heli/attitude (the estimator's attitude)"
    if kind == "nan":
        rec.u[100, 1] = np.nan
        return bags.write(rec, tmp_path / kind), "non-finite (NaN/inf) samples in /heli/actuator_cmd"
    if kind == "nan_gyro":
        rec.gyro[50, 2] = np.inf
        return bags.write(rec, tmp_path / kind), "non-finite (NaN/inf) samples in /heli/imu/data_raw"
    if kind == "gap":
        keep = np.r_[0:120, 170:300]
        r = Recording(rec.t[keep], rec.u[keep], rec.gyro[keep], rec.attitude[keep])
        return bags.write(r, tmp_path / kind), "gap of 1.020 s"
    if kind == "rig":
        return bags.write(rec, tmp_path / kind, channels=("throttle", "aileron", "elevator", "rudder")), "a different rig"
    if kind == "rate":
        r = Recording(rec.t * 0.5, rec.u, rec.gyro, rec.attitude)
        return bags.write(r, tmp_path / kind), "sample period 10.00 ms"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["no_cmd", "no_imu", "no_att", "nan", "nan_gyro", "gap", "rig", "rate"])
def test_bad_bag_one_line_error_nothing_written(tmp_path, capsys, kind):
    bag, expect = _bad(tmp_path, kind)
    with pytest.raises(bags.BagInputError, match=re.escape(expect)):
        bags.load(bag)
    out = tmp_path / "out"
    rc = cli.main(["--bag", str(bag), "--model-file", str(default_model_file()), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and expect in err[0] and str(bag) in err[0]
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == [kind]  # no temp folder left either


def test_bad_held_out_bag_or_model_file_nothing_written(tmp_path, capsys):
    """A good fitting bag with a bad --held-out bag, or a model file of another schema: one line naming it,
    exit 2, nothing written (checked before any fitting)."""
    good = bags.write(_rec(), tmp_path / "good")
    bad, expect = _bad(tmp_path, "no_cmd")
    other = tmp_path / "other_rig.yaml"
    other.write_text("body: {mass: 0.67}\nrotor: {blades: 3}\n")
    cases = [(["--held-out", str(bad), "--model-file", str(default_model_file())], f"{bad}: {expect}"),
             (["--model-file", str(other)], str(other))]
    for extra, name in cases:
        out = tmp_path / "out"
        rc = cli.main(["--bag", str(good), *extra, "--out", str(out), "--no-progress"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and name in err[0], err
        assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["good", "no_cmd", "other_rig.yaml"]


def test_data_used_against_what_the_bag_promises(tmp_path):
    """A whole bag: every sample used of the count metadata.yaml lists, not torn."""
    rec = bags.load(bags.write(_rec(), tmp_path / "b"))
    assert rec.meta["samples"] == 300 and rec.meta["promised_samples"] == 300 and rec.meta["coverage"] == 1.0
    assert rec.meta["torn"] == "" and rec.meta["data"].startswith("300 samples (6.0 s) used of the 300 /heli/imu/data_raw samples")


def test_bag_without_metadata_or_plan_says_its_length_is_unknown(tmp_path):
    bag = bags.write(_rec(), tmp_path / "b")
    (bag / "metadata.yaml").unlink()
    rec = bags.load(bag)
    assert rec.meta["coverage"] is None and "the run's length is unknown" in rec.meta["data"]


def _listing_more(bag, factor: int) -> None:
    """metadata.yaml listing ``factor`` x the messages the file holds (the file lost its tail)."""
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]:
        t["message_count"] *= factor
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))


def test_bag_holding_less_than_its_metadata_lists_is_torn_and_refused_below_the_minimum(tmp_path, capsys):
    bag = bags.write(_rec(), tmp_path / "b")
    _listing_more(bag, 3)
    with pytest.raises(bags.BagInputError, match=r"b: torn, 300 samples \(6.0 s\) usable of the 900 \(18.0 s\) metadata.yaml lists "
                       r"\(33 %\), below sysid's minimum of 50 % \(README 'Data used'\): 300 of the 900 /heli/\S+ messages"):
        bags.load(bag)
    out = tmp_path / "out"
    rc = cli.main(["--bag", str(bag), "--model-file", str(default_model_file()), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "(33 %)" in err[0] and f"below sysid's minimum of {100 * bags.MIN_COVERAGE:.0f} %" in err[0]
    assert not out.exists()


def test_torn_bag_above_the_minimum_is_used_and_named_torn(tmp_path):
    bag = bags.write(_rec(), tmp_path / "b")
    _listing_more(bag, 2)  # half: at the minimum
    rec = bags.load(bag)
    assert rec.meta["coverage"] == 0.5 and "TORN: 300 of the 600" in rec.meta["data"]
    with pytest.raises(bags.BagInputError, match="below sysid's minimum of 60 %"):
        bags.load(bag, min_coverage=0.6)
