"""Calibration fits on synthetic SEN-10724 data with known bias, scale and soft iron."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from heli_interface import calibrate as cb
from heli_msgs_py.sen10724 import MAG_SI_PER_COUNT, Sen10724Calibration, SensorCalibration
from heli_msgs_py.sen10724_sim import SimulatedSen10724
from heli_msgs_py.units import G0, RAD_PER_DEG

FIELD = np.array([1.9e-5, 0.0, -1.4e-5])  # T, |B| = 23.6 uT
SOFT = np.array([[0.83181, 0.00763019, -0.0193070], [0.00763019, 0.884438, -0.0228394], [-0.0193070, -0.0228394, 0.992902]])  # eq. 4.3


def board() -> Sen10724Calibration:
    """A board with the thesis' table 4.3-4.5 imperfections (plus a small accel cross-axis term)."""
    acc = np.diag(G0 * np.array([0.0034, 0.0036, 0.0038]))
    acc[0, 1] = acc[1, 0] = 0.0001 * G0
    cal = Sen10724Calibration()
    cal.accel = SensorCalibration(bias=np.array([-5.5, -39.0, -9.5]), matrix=acc)
    cal.gyro = SensorCalibration(bias=np.array([-22.07, 44.913, -4.195]), matrix=cal.gyro.matrix)
    cal.mag = SensorCalibration(bias=np.array([77.3798, 161.385, -144.782]), matrix=SOFT * MAG_SI_PER_COUNT * 1.1)
    return cal


def random_orientations(n: int, seed: int = 1) -> np.ndarray:
    """Raw counts (n, 9) of a static board in n random orientations (noise on)."""
    rot = Rotation.random(n, random_state=seed)
    f = rot.inv().apply([0, 0, G0])
    m = rot.inv().apply(FIELD)
    return SimulatedSen10724(board(), seed=seed).sample_batch(0.02, np.zeros((n, 3)), f, m)


def test_accel_and_mag_ellipsoid_recover_bias_and_matrix():
    truth = board()
    raw = random_orientations(2000)
    acc = cb.accel_ellipsoid(raw[:, 0:3])
    assert np.max(np.abs(acc.bias - truth.accel.bias)) < 1.0  # within 1 count
    assert np.max(np.abs(acc.matrix - truth.accel.matrix)) / np.max(np.abs(truth.accel.matrix)) < 0.01
    assert acc.residual < 0.01
    mag = cb.mag_ellipsoid(raw[:, 6:9], field_t=float(np.linalg.norm(FIELD)))
    assert np.max(np.abs(mag.bias - truth.mag.bias)) < 1.0
    assert np.max(np.abs(mag.matrix - truth.mag.matrix)) / np.max(np.abs(truth.mag.matrix)) < 0.01


def sweeps(n_per: int = 720) -> np.ndarray:
    """The thesis' accel procedure: 360 deg about y (x down first), about x and about z (y down first), noise off."""
    ang = np.linspace(0, 2 * np.pi, n_per, endpoint=False)
    rots = [
        Rotation.from_rotvec(np.outer(ang, ax)) * Rotation.from_rotvec(start)
        for ax, start in (([0, 1, 0], [0, math.pi / 2, 0]), ([1, 0, 0], [math.pi / 2, 0, 0]), ([0, 0, 1], [math.pi / 2, 0, 0]))
    ]
    r = Rotation.concatenate(rots)
    f = r.inv().apply([0, 0, G0])
    n = len(f)
    return SimulatedSen10724(board(), noise_enabled=False).sample_batch(0.02, np.zeros((n, 3)), f, r.inv().apply(FIELD))


def test_accel_max_min_method_on_the_thesis_sweeps():
    truth = board()
    fit = cb.accel_minmax(sweeps()[:, 0:3])
    assert np.max(np.abs(fit.bias - truth.accel.bias)) < 1.0
    diag_truth = np.diag(truth.accel.matrix)
    assert np.max(np.abs(np.diag(fit.matrix) - diag_truth) / diag_truth) < 0.01
    y = Sen10724Calibration.from_dict({"accel": {"bias": fit.bias.tolist(), "scale": (np.diag(fit.matrix) / G0).tolist()}})
    assert np.allclose(y.accel.matrix, fit.matrix)  # the thesis' K (g/count) form of the YAML


def test_gyro_static_bias_rejects_motion():
    truth = board()
    s = SimulatedSen10724(truth, seed=4)
    n_static, n_move = 500, 250
    t = np.arange(n_move) * 0.02
    rates = np.zeros((n_static + n_move, 3))
    rates[n_static:, 2] = 10 * RAD_PER_DEG  # slow constant-rate sweep: small std, shifted mean
    yaw = np.concatenate([np.zeros(n_static), 10 * RAD_PER_DEG * t])
    rot = Rotation.from_euler("z", yaw[:, None])
    f, m = rot.inv().apply([0, 0, G0]), rot.inv().apply(FIELD)
    raw = s.sample_batch(0.02, rates, f, m)
    fit, info = cb.gyro_bias_static(raw[:, 3:6], raw[:, 0:3], raw[:, 6:9])
    assert np.max(np.abs(fit.bias - truth.gyro.bias)) < 1.0
    assert info["rejected_blocks"] == n_move // 50 and info["static_blocks"] == n_static // 50
    with pytest.raises(cb.CalibrationRejected, match="moved"):
        cb.gyro_bias_static(raw[n_static:, 3:6], raw[n_static:, 0:3], raw[n_static:, 6:9], min_static_blocks=3)


def test_ellipsoid_needs_enough_orientations():
    with pytest.raises(cb.CalibrationRejected):
        cb.ellipsoid_fit(np.tile([1.0, 2.0, 3.0], (50, 1)))


def test_cli_from_a_rosbag_writes_yaml_that_loads(tmp_path):
    raw = random_orientations(2000, seed=2)
    bag = tmp_path / "calib_bag"
    cb.write_bag(bag, raw)
    assert np.array_equal(cb.read_bag(bag), raw)
    out = tmp_path / "cal.yaml"
    # gyro from its own static record (the random orientations are separate static poses, not a window)
    gbag = tmp_path / "gyro_bag"
    cb.write_bag(
        gbag,
        SimulatedSen10724(board(), seed=6).sample_batch(0.02, np.zeros((600, 3)), np.tile([0, 0, G0], (600, 1)), np.tile(FIELD, (600, 1))),
    )
    assert cb.main(["--bag", str(bag), "--gyro-bag", str(gbag), "--mag-field-ut", "23.6008", "-o", str(out)]) == 0
    cal = Sen10724Calibration.load_yaml(out)
    truth = board()
    for s in ("accel", "gyro", "mag"):
        assert np.max(np.abs(getattr(cal, s).bias - getattr(truth, s).bias)) < 1.0, s
    assert np.max(np.abs(cal.mag.matrix - truth.mag.matrix)) / np.max(np.abs(truth.mag.matrix)) < 0.01
    assert "accel ellipsoid" in out.read_text()  # residuals in the header
