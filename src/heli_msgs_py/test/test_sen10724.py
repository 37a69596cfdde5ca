"""Raw counts <-> SI for the SEN-10724 (the one conversion of sim and hardware)."""

import numpy as np
import pytest

from heli_msgs_py import sen10724 as s
from heli_msgs_py.units import G0, RAD_PER_DEG


def test_signed_and_unsigned_counts():
    assert s.to_signed16(65535) == -1
    assert s.to_signed16(32768) == -32768
    assert s.to_signed16(32767) == 32767
    assert s.to_signed16(-5) == -5
    assert np.array_equal(s.to_signed16(np.array([0, 65280, 256])), [0, -256, 256])
    with pytest.raises(ValueError):
        s.to_signed16(70000)
    with pytest.raises(ValueError):
        s.to_signed16(-40000)


def test_datasheet_defaults():
    cal = s.Sen10724Calibration()
    gyro, accel, mag = cal.raw_to_si([0, 0, 256, 14, 0, 0, 0, 0, 1300])
    assert accel[2] == pytest.approx(G0)
    assert gyro[0] == pytest.approx(14 / 14.375 * RAD_PER_DEG)
    assert mag[2] == pytest.approx(1e-4)


def thesis_cal() -> s.Sen10724Calibration:
    return s.Sen10724Calibration.from_dict(
        {
            "accel": {"bias": [-5.5, -39.0, -9.5], "scale": [0.0034, 0.003, 0.0038], "axis_map": ["-x", "y", "z"]},
            "gyro": {"bias": [-22.07, 44.913, -4.195], "axis_map": ["x", "-y", "-z"]},
            "mag": {
                "bias": [77.3798, 161.385, -144.782],
                "matrix": [0.83181, 0.00763019, -0.019307, 0.00763019, 0.884438, -0.0228394, -0.019307, -0.0228394, 0.992902],
            },
        }
    )


def test_thesis_tables_4_3_to_4_5():
    cal = thesis_cal()
    # accel: (raw - bias) * scale g, then axis map [-x, y, z]
    gyro, accel, mag = cal.raw_to_si([-5.5 + 100, -39.0, -9.5 + 1 / 0.0038, -22.07, 44.913 + 14.375, -4.195, 77.3798, 161.385, -144.782])
    assert accel == pytest.approx([-100 * 0.0034 * G0, 0.0, G0])
    assert gyro == pytest.approx([0.0, -RAD_PER_DEG, 0.0])
    assert mag == pytest.approx([0.0, 0.0, 0.0], abs=1e-15)


def test_full_follows_a_new_matrix_and_is_read_only():
    """``full`` is kept between calls (per-sample conversions): a field given a new array is seen
    at once, and the shared product cannot be edited in place."""
    cal = thesis_cal()
    sc = cal.accel
    first = sc.full
    assert sc.full is first and np.array_equal(first, sc.axis_map @ sc.matrix)
    with pytest.raises(ValueError):
        first[0, 0] = 1.0
    sc.matrix = sc.matrix * 2.0
    assert np.array_equal(sc.full, 2.0 * first)
    sc.axis_map = np.eye(3)
    assert np.array_equal(sc.full, sc.matrix)
    assert cal.raw_to_si(np.ones(9))[1] == pytest.approx((1.0 - sc.bias) @ sc.matrix.T)


def test_inverse_roundtrip_vectorised():
    cal = thesis_cal()
    rng = np.random.default_rng(1)
    g, a, m = rng.normal(size=(50, 3)), rng.normal(size=(50, 3)) * 9.8, rng.normal(size=(50, 3)) * 4e-5
    raw = cal.si_to_raw(g, a, m)
    g2, a2, m2 = cal.raw_to_si(raw)
    assert np.allclose(g, g2) and np.allclose(a, a2) and np.allclose(m, m2)


def test_yaml_roundtrip(tmp_path):
    cal = thesis_cal()
    p = tmp_path / "cal.yaml"
    cal.save_yaml(p, header="test")
    back = s.Sen10724Calibration.load_yaml(p)
    for name in s.SENSORS:
        a, b = getattr(cal, name), getattr(back, name)
        assert np.allclose(a.bias, b.bias) and np.allclose(a.matrix, b.matrix) and np.array_equal(a.axis_map, b.axis_map)


@pytest.mark.parametrize(
    "d,match",
    [
        ({"acel": {}}, "unknown calibration section"),
        ({"accel": {"bias": [1, 2]}}, "3 finite numbers"),
        ({"accel": {"bias": [1, 2, float("nan")]}}, "3 finite numbers"),
        ({"gyro": {"axis_map": ["x", "x", "z"]}}, "signed permutation"),
        ({"gyro": {"axis_map": ["x", "w", "z"]}}, "bad axis"),
        ({"mag": {"matrix": [0] * 9}}, "singular"),
        ({"mag": {"scale": [1, 1, 1], "matrix": [1, 0, 0, 0, 1, 0, 0, 0, 1]}}, "either scale or matrix"),
        ({"mag": {"gain": 3}}, "unknown key"),
    ],
)
def test_bad_calibration_rejected(d, match):
    with pytest.raises(s.CalibrationError, match=match):
        s.Sen10724Calibration.from_dict(d)
