"""calibrate joints (issue 23): a simulated sweep -> CSV -> params file whose joints.* fit the truth."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from heli_interface.calibrate import main as calibrate_main
from heli_interface.calibrate_joints import write_sweep_csv
from heli_msgs_py import joints
from heli_msgs_py.pot_sim import draw_truths
from heli_msgs_py.pot_sweep import simulate_sweep


@pytest.fixture(scope="module")
def sweep():
    truths = draw_truths(11)
    mount = joints.rpy_matrix((0.0, math.radians(2.0), math.radians(-1.5)))
    return truths, simulate_sweep(truths, mount, seed=11)


def test_fit_matches_the_truth_and_loads_as_interface_params(tmp_path, sweep, capsys) -> None:
    truths, sw = sweep
    write_sweep_csv(tmp_path / "sweep.csv", sw.t, sw.raw, sw.adc)
    rc = calibrate_main(["joints", "--csv", str(tmp_path / "sweep.csv"), "--field-heading-deg", f"{math.degrees(sw.field_heading_rad)}",
                         "-o", str(tmp_path / "joints.yaml")])
    out = capsys.readouterr().out
    assert rc == 0 and "rest poses: 50" in out and "gravity residual" in out
    params = yaml.safe_load((tmp_path / "joints.yaml").read_text())["/**"]["ros__parameters"]
    cfg = joints.config_from_values(params, 3)
    assert cfg.mount_rpy[1] == pytest.approx(math.radians(2.0), abs=math.radians(0.2))
    assert cfg.mount_rpy[2] == pytest.approx(math.radians(-1.5), abs=math.radians(0.2))
    for name, pot in zip(cfg.present, cfg.pots, strict=True):
        ang = np.linspace(-0.5, 0.5, 21)
        cnt = truths[name].ideal_counts(ang) - 0.5  # the mean analogRead count
        err = np.degrees(pot.to_rad(cnt) - ang)
        assert np.sqrt(np.mean(err**2)) < 0.15, name
        assert 0.0 < pot.accuracy_rad < math.radians(0.3)


def test_too_few_rest_poses_is_one_line_exit_2(tmp_path, sweep, capsys) -> None:
    _, sw = sweep
    k = 400  # the first seconds: a handful of poses
    write_sweep_csv(tmp_path / "short.csv", sw.t[:k], sw.raw[:k], sw.adc[:k])
    rc = calibrate_main(["joints", "--csv", str(tmp_path / "short.csv"), "-o", str(tmp_path / "j.yaml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "rest poses" in err[0]
    assert not (tmp_path / "j.yaml").exists()


def test_missing_adc_column_is_exit_2(tmp_path, sweep, capsys) -> None:
    _, sw = sweep
    write_sweep_csv(tmp_path / "two.csv", sw.t, sw.raw, sw.adc[:, :2])
    rc = calibrate_main(["joints", "--csv", str(tmp_path / "two.csv"), "-o", str(tmp_path / "j.yaml")])
    assert rc == 2 and "A2" in capsys.readouterr().err


def test_simulate_fits_the_simulated_rigs_pots(tmp_path, capsys) -> None:
    """`calibrate joints --simulate SEED --pot-errors`: the calibration of the pots plant_node / hil_node /
    firmware_emulator draw for that seed (pot_sim.draw_truths): their offsets within 0.2 deg."""
    out = tmp_path / "j.yaml"
    assert calibrate_main(["joints", "--simulate", "3", "--pot-errors", "--record", str(tmp_path / "s.csv"), "-o", str(out)]) == 0
    vals = yaml.safe_load(out.read_text())["/**"]["ros__parameters"]
    cfg = joints.config_from_values(vals, 3)
    truths = draw_truths(3)
    for name, cal in zip(cfg.present, cfg.pots, strict=True):
        counts_at_zero = truths[name].ideal_counts(0.0) - 0.5  # the mean analogRead count at the joint's 0
        goal = 0.5 if name == "gimbal_yaw" else 0.2  # deg (bench_joints' goals)
        assert abs(math.degrees(float(cal.to_rad(counts_at_zero)))) < goal, name
    assert "simulated sweep, seed 3, seeded pot errors" in out.read_text()
    assert (tmp_path / "s.csv").stat().st_size > 0
