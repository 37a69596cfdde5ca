"""sysid's DIR/intervals.yaml (issue 24): the fitted parameters' values and 95 % intervals, read back by `tune --sysid`."""

from __future__ import annotations

import numpy as np
import yaml

from heli_bringup.tuning import read_intervals
from heli_sysid.cli import intervals_text
from heli_sysid.fit import FitResult


def test_intervals_file_round_trip(tmp_path):
    res = FitResult(keys=["inertia_cg.2", "tau_f", "inertia_cg.0"], fitted=["inertia_cg.2", "tau_f"],
                    held={"inertia_cg.0": "not separable from inertia_cg.1 (r = 0.98)"},
                    prior={"inertia_cg.2": 0.0075, "tau_f": 0.05, "inertia_cg.0": 0.003},
                    value={"inertia_cg.2": 0.008, "tau_f": 0.048, "inertia_cg.0": 0.003},
                    ci95={"inertia_cg.2": 0.0002, "tau_f": 0.01}, ci95_data={"inertia_cg.2": 0.0001, "tau_f": 0.004},
                    corr=np.eye(2), aliases={}, cost=0.0, rms_att_deg=0.1, rms_rate=0.01, iterations=3, wall_s=1.0)
    p = tmp_path / "intervals.yaml"
    p.write_text(intervals_text(res))
    doc = yaml.safe_load(p.read_text())
    assert doc["parameters"]["inertia_cg.2"]["status"] == "identified"
    assert doc["parameters"]["tau_f"]["status"].startswith("fitted, weak")
    assert doc["held"] == {"inertia_cg.0": "not separable from inertia_cg.1 (r = 0.98)"}
    iv = read_intervals(p)
    assert set(iv) == {"inertia_cg.2", "tau_f"}
    assert iv["tau_f"].value == 0.048 and iv["tau_f"].ci95 == 0.01
