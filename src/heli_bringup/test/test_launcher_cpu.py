"""launch_rig's loop CPU per sample (launcher.loop_cpu_per_sample): start-up excluded."""

from __future__ import annotations

from heli_bringup.launcher import loop_cpu_per_sample


def test_cpu_per_sample_counts_from_the_loop_start() -> None:
    # 2 s of sim at 20 ms = 100 samples; the plant spent 0.3 s in the loop, the recorder 0.1 s
    per = loop_cpu_per_sample({"plant": 1.5, "recorder": 0.9}, {"plant": 1.2, "recorder": 0.8}, 2.0, 0.02)
    assert per.keys() == {"plant", "recorder"}
    assert abs(per["plant"] - 3000.0) < 1e-6 and abs(per["recorder"] - 1000.0) < 1e-6


def test_nodes_not_measured_are_left_out() -> None:
    assert loop_cpu_per_sample({"plant": 1.5, "pid": None}, {"plant": 1.0, "pid": 0.5}, 1.0, 0.02) == {"plant": 10000.0}
    assert loop_cpu_per_sample({"plant": 1.5, "cekf": 2.0}, {"plant": 1.0}, 1.0, 0.02) == {"plant": 10000.0}


def test_no_loop_no_figures() -> None:
    assert loop_cpu_per_sample({"plant": 1.5}, None, 1.0, 0.02) == {}
    assert loop_cpu_per_sample({"plant": 1.5}, {"plant": 1.0}, None, 0.02) == {}
    assert loop_cpu_per_sample({"plant": 1.5}, {"plant": 1.0}, 0.0, 0.02) == {}
