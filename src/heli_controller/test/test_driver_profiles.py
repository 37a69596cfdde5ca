"""Output driver (fig. 4.12) and reference profiles (fig. 4.13 reconstruction)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_controller.driver import Channel, DriverConfig, drive
from heli_controller.profiles import FIG_4_13, ZERO, from_thesis_deg, timed
from heli_msgs_py.channels import ACTUATOR_CHANNELS


def test_driver_maps_axes_to_inputs_with_gain_offset_limits():
    cfg = DriverConfig(
        collective=0.02,
        lateral=Channel(gain=0.1, offset=0.01, min=-0.2, max=0.2),
        longitudinal=Channel(gain=-0.5, offset=0.0, min=-0.3, max=0.3),
        pedal=Channel(gain=2.0, offset=-0.1, min=-1.0, max=1.0),
    )
    u, lim = drive(cfg, 1.0, 0.2, 0.3)
    assert ACTUATOR_CHANNELS == ("collective", "lateral", "longitudinal", "pedal")
    assert u == pytest.approx([0.02, 0.11, -0.1, 0.5])
    assert lim == [False, False, False]
    u, lim = drive(cfg, 10.0, 1.0, -1.0)
    assert u == pytest.approx([0.02, 0.2, -0.3, -1.0])
    assert lim == [True, True, True]


def test_channel_pid_range_is_preimage_of_limits():
    for ch in (Channel(0.1, 0.01, -0.2, 0.2), Channel(-0.5, 0.05, -0.3, 0.3)):
        lo, hi = ch.pid_range()
        assert lo < hi
        assert sorted([ch.apply(lo)[0], ch.apply(hi)[0]]) == pytest.approx([ch.min, ch.max])
        assert not ch.apply(0.999 * hi + 0.001 * lo)[1]
    assert Channel(0.0).pid_range() == (-math.inf, math.inf)
    assert "min (1.0) > max (0.0)" in Channel(1.0, 0.0, 1.0, 0.0).validate()


def test_fig_4_13_shape():
    deg = math.pi / 180
    assert np.all(FIG_4_13.at(0.0) == 0) and np.all(FIG_4_13.at(9.99) == 0)  # hover hold
    assert FIG_4_13.at(10.0)[2] != 0 and FIG_4_13.at(10.0)[0] == 0 and FIG_4_13.at(10.0)[1] == 0  # yaw step alone at 10 s
    assert all(FIG_4_13.at(40.0)[i] != FIG_4_13.at(39.99)[i] for i in range(3))  # all three change at 40 s
    assert np.all(FIG_4_13.at(FIG_4_13.duration) == 0)  # back to zero
    returns = [FIG_4_13.step_times(i)[-1] for i in range(3)]
    assert len(set(returns)) == 3 and min(returns) > 40.0  # ...at different instants
    # thesis z-down degrees -> FLU radians: pitch and yaw change sign
    p = from_thesis_deg([(1.0, 5.0, 10.0, 20.0)], 2.0)
    assert p.at(1.5) == pytest.approx([5 * deg, -10 * deg, -20 * deg])
    f = timed(FIG_4_13, 100.0)
    assert np.all(f(109.9) == 0) and f(110.0)[2] == FIG_4_13.at(10.0)[2]
    assert np.all(ZERO.at(123.0) == 0)
