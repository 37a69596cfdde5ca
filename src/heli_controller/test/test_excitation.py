"""Identification excitation profiles (heli_controller.excitation): shape, band, amplitude, channels."""

from __future__ import annotations

import numpy as np
import pytest

from heli_controller.excitation import (
    DEFAULT_AMPLITUDE,
    F_MAX,
    F_MIN,
    PROFILE_NAMES,
    Excitation,
    add_and_saturate,
    check_channels,
    parse_channels,
)
from heli_msgs_py.channels import ACTUATOR_CHANNELS

TS = 0.02


@pytest.mark.parametrize("profile", [p for p in PROFILE_NAMES if p != "none"])
def test_peak_amplitude_and_channels(profile):
    ex = Excitation(profile, channels=("lateral", "pedal"), scale=0.5, period=20.0)
    u = ex.series(np.arange(0, 40, TS))
    for i, c in enumerate(ACTUATOR_CHANNELS):
        peak = np.max(np.abs(u[:, i]))
        if c in ("lateral", "pedal"):
            assert peak == pytest.approx(0.5 * DEFAULT_AMPLITUDE[c], rel=0.02), (c, peak)
        else:
            assert peak == 0.0


def test_none_and_outside_duration_are_zero():
    assert not np.any(Excitation("none").series(np.arange(0, 10, TS)))
    ex = Excitation("multisine", duration=5.0)
    assert not np.any(ex.series(np.arange(5.0, 10.0, TS)))
    assert not np.any(ex.at(-0.1))
    assert np.any(ex.series(np.arange(0, 5.0, TS)))


def test_multisine_band_and_orthogonal_channels():
    ex = Excitation("multisine", channels=("lateral", "longitudinal", "pedal"), period=20.0)
    t = np.arange(0, 20.0, TS)
    u = ex.series(t)
    f = np.fft.rfftfreq(t.size, TS)
    spec = np.abs(np.fft.rfft(u[:, 1:], axis=0))
    for i in range(3):
        lines = f[spec[:, i] > 1e-6 * spec[:, i].max()]
        assert lines.min() >= F_MIN - 1e-9 and lines.max() <= F_MAX + 1e-9
    on = spec > 1e-6 * spec.max(axis=0)
    assert not np.any(on[:, 0] & on[:, 1]) and not np.any(on[:, 1] & on[:, 2])  # no shared frequency line


def test_chirp_sweeps_the_band():
    ex = Excitation("chirp", channels=("lateral",), period=20.0)
    t = np.arange(0, 20.0, 0.001)
    x = ex.series(t)[:, 1]
    zc = t[1:][np.diff(np.sign(x)) != 0]
    f_start = 1.0 / (2 * np.diff(zc[:3]).mean())
    f_end = 1.0 / (2 * np.diff(zc[-3:]).mean())
    assert f_start < 2 * F_MIN and f_end > 0.8 * F_MAX


def test_3211_and_doublet_pulse_pattern():
    ex = Excitation("3211", channels=("longitudinal",), pulse=0.3)
    x = ex.series(np.arange(0, 2.1, 0.01) + 0.005)[:, 2] / DEFAULT_AMPLITUDE["longitudinal"]
    signs = np.sign(x[: int(2.1 / 0.01)])
    runs = [len(list(g)) for g in np.split(signs, np.nonzero(np.diff(signs))[0] + 1)]
    assert runs[:4] == [90, 60, 30, 30]  # 3, 2, 1, 1 x 0.3 s at 10 ms
    d = Excitation("doublet", channels=("lateral", "pedal"), pulse=0.5)
    # the channels take turns: lateral first, then pedal after one slot (2 x 1 s)
    assert d.at(0.1)[1] > 0 and d.at(0.6)[1] < 0 and d.at(0.1)[3] == 0
    assert d.at(2.1)[3] > 0 and d.at(2.1)[1] == 0


def test_channels_parsing_and_bad_values():
    assert parse_channels("all") == ACTUATOR_CHANNELS
    assert parse_channels("pedal, lateral") == ("lateral", "pedal")
    for bad in ("", "roll", "lateral,lateral", 3):
        assert check_channels(bad) is not None
    with pytest.raises(ValueError):
        Excitation("sweep")
    with pytest.raises(ValueError):
        Excitation("multisine", scale=float("nan"))
    with pytest.raises(ValueError):
        Excitation("multisine", period=1.0)


def test_add_and_saturate():
    u, hit = add_and_saturate([0.0183, 0.9, -0.2, 0.0], [0.0, 0.3, -0.1, 0.05], [-1] * 4, [1] * 4)
    assert u == pytest.approx([0.0183, 1.0, -0.3, 0.05]) and hit == ("lateral",)
