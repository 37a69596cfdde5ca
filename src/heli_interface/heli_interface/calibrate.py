"""SEN-10724 calibration from raw counts (thesis 3.3.1, 4.3) -> the YAML Sen10724Calibration loads.

Fits (all in board axes, counts):

- accelerometer, max/min method (eqs. 3.5-3.6): ``b = (max + min) / 2``, ``K = 1 / (max - b)``
  (g per count) from slow 360 deg sweeps about each axis;
- accelerometer, least-squares ellipsoid: ``|W (a - b)| = 1 g`` with W symmetric
  (scale and cross-axis), matrix = G0 W in (m/s^2)/count;
- gyroscope bias: mean over the static parts of the record. The record is cut in blocks
  (``block`` samples); a block is static when the per-axis std of gyro and accel is below
  a threshold (gyro, accel and mag: a constant-rate turn about the vertical leaves gyro
  std and accel unchanged but moves the field) and its gyro mean is within a threshold
  of the median block mean. Too few static blocks ->
  :class:`CalibrationRejected` ("the window moved");
- magnetometer hard and soft iron: ellipsoid fit ``|M_s (m - b)| = R`` (eq. 3.4 / 4.3), R
  the local field in tesla if given, else the mean radius at the datasheet gain.

Input (raw counts, RAW_FIELDS order): a rosbag2 (sqlite3 or mcap) with the
``imu/raw_counts`` topic (std_msgs/Int32MultiArray, 9 signed counts, published by
interface_node), a CSV with columns ax..mz, or live from the device over serial.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import sqrtm

from heli_msgs_py import cli
from heli_msgs_py.sen10724 import (
    GYRO_SI_PER_COUNT,
    MAG_SI_PER_COUNT,
    RAW_FIELDS,
    Sen10724Calibration,
    SensorCalibration,
)
from heli_msgs_py.units import G0

RAW_COUNTS_TOPIC = "/heli/imu/raw_counts"


class CalibrationRejected(ValueError):
    """The data cannot give this calibration (moved during a static window, too few points)."""


@dataclass
class Fit:
    """Result of one sensor fit: bias (counts), matrix (SI per count), residual (rms, relative)."""

    bias: np.ndarray
    matrix: np.ndarray
    residual: float
    method: str
    n: int


# --- fits ---------------------------------------------------------------------------------
def accel_minmax(acc: np.ndarray) -> Fit:
    """Thesis eqs. 3.5-3.6: bias (max+min)/2, scale 1/(max-bias) g/count per axis."""
    a = np.asarray(acc, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) < 10:
        raise CalibrationRejected("accel max/min needs at least 10 samples (N, 3)")
    hi, lo = a.max(axis=0), a.min(axis=0)
    bias = (hi + lo) / 2.0
    half = hi - bias
    if np.any(half <= 0):
        raise CalibrationRejected("accel max/min: an axis never changed")
    matrix = np.diag(G0 / half)
    norm = np.linalg.norm((a - bias) @ matrix.T, axis=1) / G0
    return Fit(bias, matrix, float(np.sqrt(np.mean((norm - 1.0) ** 2))), "max_min", len(a))


def ellipsoid_fit(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares ellipsoid ``|W (x - c)| = 1``, W symmetric positive definite.

    Algebraic fit of ``x^T A x + 2 b^T x = 1`` on normalised data (9 unknowns), then
    ``c = -A^-1 b`` and ``W = sqrtm(A / (1 + c^T A c))``. Returns (c, W, rms of |W(x-c)| - 1).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) < 20:
        raise CalibrationRejected("ellipsoid fit needs at least 20 points (N, 3)")
    mu = x.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((x - mu) ** 2, axis=1))))
    if s <= 0:
        raise CalibrationRejected("ellipsoid fit: all points equal")
    y = (x - mu) / s
    X, Y, Z = y.T
    D = np.column_stack([X * X, Y * Y, Z * Z, 2 * X * Y, 2 * X * Z, 2 * Y * Z, 2 * X, 2 * Y, 2 * Z])
    v, *_ = np.linalg.lstsq(D, np.ones(len(y)), rcond=None)
    A = np.array([[v[0], v[3], v[4]], [v[3], v[1], v[5]], [v[4], v[5], v[2]]])
    b = v[6:9]
    try:
        c = -np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        raise CalibrationRejected("ellipsoid fit: degenerate quadric (not enough orientations)") from None
    k = 1.0 + c @ A @ c
    At = A / k
    if np.any(np.linalg.eigvalsh(At) <= 0):
        raise CalibrationRejected("ellipsoid fit: the quadric is not an ellipsoid (not enough orientations)")
    W = np.real(sqrtm(At)) / s
    W = (W + W.T) / 2.0
    centre = mu + s * c
    r = np.linalg.norm((x - centre) @ W.T, axis=1)
    return centre, W, float(np.sqrt(np.mean((r - 1.0) ** 2)))


def accel_ellipsoid(acc: np.ndarray) -> Fit:
    """Ellipsoid fit of the accelerometer to |a| = 1 g: matrix in (m/s^2)/count."""
    c, W, res = ellipsoid_fit(acc)
    return Fit(c, G0 * W, res, "ellipsoid", len(acc))


def mag_ellipsoid(mag: np.ndarray, field_t: float | None = None) -> Fit:
    """Hard iron (bias) and soft iron (symmetric matrix) to a sphere of radius ``field_t`` (T).

    Without ``field_t`` the sphere radius is the geometric mean semi-axis at the
    datasheet gain, so the matrix keeps the nominal sensitivity on average.
    """
    c, W, res = ellipsoid_fit(mag)
    r_counts = float(np.linalg.det(W)) ** (-1.0 / 3.0)
    radius = field_t if field_t else r_counts * MAG_SI_PER_COUNT
    return Fit(c, W * radius, res, "ellipsoid", len(mag))


def gyro_bias_static(
    gyro: np.ndarray,
    accel: np.ndarray | None = None,
    mag: np.ndarray | None = None,
    block: int = 50,
    max_gyro_std: float = 10.0,  # ITG-3200 noise ~5.5 counts rms (0.38 deg/s)
    max_accel_std: float = 4.0,  # ADXL345 noise ~1 count rms
    max_mean_dev: float = 5.0,  # 0.35 deg/s: a slow sweep shifts the block mean
    max_mag_std: float = 8.0,  # HMC5843 noise ~4 counts: a turn about the vertical moves the field
    min_static_blocks: int = 3,
) -> tuple[Fit, dict[str, int]]:
    """Gyro bias (counts) = mean of the static blocks; thresholds in counts."""
    g = np.asarray(gyro, dtype=float)
    n_blocks = len(g) // block
    if n_blocks < min_static_blocks:
        raise CalibrationRejected(f"gyro bias: {len(g)} samples < {min_static_blocks} blocks of {block}")
    gb = g[: n_blocks * block].reshape(n_blocks, block, 3)
    static = np.all(gb.std(axis=1) <= max_gyro_std, axis=1)
    if accel is not None:
        ab = np.asarray(accel, dtype=float)[: n_blocks * block].reshape(n_blocks, block, 3)
        static &= np.all(ab.std(axis=1) <= max_accel_std, axis=1)
    if mag is not None:
        mb = np.asarray(mag, dtype=float)[: n_blocks * block].reshape(n_blocks, block, 3)
        static &= np.all(mb.std(axis=1) <= max_mag_std, axis=1)
    means = gb.mean(axis=1)
    if static.any():
        med = np.median(means[static], axis=0)
        static &= np.all(np.abs(means - med) <= max_mean_dev, axis=1)
    info = {"blocks": int(n_blocks), "static_blocks": int(static.sum()), "rejected_blocks": int(n_blocks - static.sum())}
    if static.sum() < min_static_blocks:
        raise CalibrationRejected(f"gyro bias: only {int(static.sum())} of {n_blocks} blocks static (the rig moved)")
    samples = gb[static].reshape(-1, 3)
    bias = samples.mean(axis=0)
    res = float(np.sqrt(np.mean(np.sum((samples - bias) ** 2, axis=1))))
    return Fit(bias, np.eye(3) * GYRO_SI_PER_COUNT, res, "static_mean", len(samples)), info


# --- inputs -------------------------------------------------------------------------------
def read_bag(path: str | Path, topic: str = RAW_COUNTS_TOPIC) -> np.ndarray:
    """Raw counts (N, 9) from a rosbag2 topic of std_msgs/Int32MultiArray (rosbags library)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from heli_msgs_py.yaml_file import one_line

    if not Path(path).is_dir():
        raise CalibrationRejected(f"{path}: not a rosbag2 folder")
    rows = []
    try:
        with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            conns = [c for c in reader.connections if c.topic == topic]
            if not conns:
                raise CalibrationRejected(f"{path}: no topic {topic} (topics: {sorted({c.topic for c in reader.connections})})")
            for conn, _t, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                d = np.asarray(msg.data, dtype=np.int64)
                if d.shape == (9,):
                    rows.append(d)
    except CalibrationRejected:
        raise
    except Exception as e:  # noqa: BLE001 - rosbags' errors on a broken bag have no common base
        raise CalibrationRejected(f"{path}: not a readable rosbag2 ({type(e).__name__}: {one_line(e, 160)})") from None
    return np.array(rows, dtype=np.int64).reshape(-1, 9)


def write_bag(path: str | Path, raw: np.ndarray, topic: str = RAW_COUNTS_TOPIC, rate_hz: float = 50.0) -> None:
    """Write raw counts (N, 9) as std_msgs/Int32MultiArray to a new rosbag2 (sqlite3); for tests and replays."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    M, L, D = (ts.types[f"std_msgs/msg/{n}"] for n in ("Int32MultiArray", "MultiArrayLayout", "MultiArrayDimension"))
    layout = L(dim=[D(label=",".join(RAW_FIELDS), size=9, stride=9)], data_offset=0)
    with Writer(Path(path), version=9) as w:
        conn = w.add_connection(topic, M.__msgtype__, typestore=ts)
        for i, row in enumerate(np.asarray(raw)):
            msg = M(layout=layout, data=np.asarray(row, dtype=np.int32))
            w.write(conn, int(1_000_000_000 + i * 1e9 / rate_hz), ts.serialize_cdr(msg, M.__msgtype__))


CSV_MAX_BYTES = 64 << 20  # bytes: an hour of 50 Hz raw counts is ~10 MB; larger files are refused unread


def read_csv(path: str | Path) -> np.ndarray:
    """Raw counts (N, 9) from a CSV with a header naming ax..mz (the emulator's truth log works)."""
    import csv
    import io

    from heli_msgs_py.yaml_file import read_text

    reader = csv.DictReader(io.StringIO(read_text(path, CSV_MAX_BYTES), newline=""))
    missing = [k for k in RAW_FIELDS if k not in (reader.fieldnames or [])]
    if missing:
        raise CalibrationRejected(f"{path}: no column(s) {', '.join(missing)} in the header")
    rows = [r for r in reader if r.get("kind", "ok") == "ok"]
    try:
        return np.array([[int(float(r[k])) for k in RAW_FIELDS] for r in rows], dtype=np.int64).reshape(-1, 9)
    except (TypeError, ValueError, OverflowError) as e:
        raise CalibrationRejected(f"{path}: a row that is not raw counts ({e})") from None


def read_serial(port: str, seconds: float, baud: int = 115200) -> np.ndarray:
    """Raw counts (N, 9) read live from the device for ``seconds`` (malformed lines skipped)."""
    from heli_interface.protocol import ParseError, parse_sample
    from heli_interface.serial_backend import SerialLink

    link = SerialLink(port, baud)
    rows = []
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            for ln in link.poll():
                with contextlib.suppress(ParseError):
                    rows.append(parse_sample(ln.data))
    finally:
        link.close()
    return np.array(rows, dtype=np.int64).reshape(-1, 9)


# --- CLI ----------------------------------------------------------------------------------
def calibrate(
    raw: np.ndarray,
    base: Sen10724Calibration | None = None,
    accel_method: str = "ellipsoid",
    mag_method: str = "ellipsoid",
    gyro_method: str = "static",
    gyro_raw: np.ndarray | None = None,
    mag_field_t: float | None = None,
) -> tuple[Sen10724Calibration, list[str]]:
    """Fit the requested sensors; keep the others (and all axis maps) from ``base``."""
    cal = base or Sen10724Calibration()
    report: list[str] = []
    raw = np.asarray(raw, dtype=float)
    if accel_method != "none":
        f = accel_minmax(raw[:, 0:3]) if accel_method == "max_min" else accel_ellipsoid(raw[:, 0:3])
        cal.accel = SensorCalibration(bias=f.bias, matrix=f.matrix, axis_map=cal.accel.axis_map)
        report.append(f"accel {f.method}: n={f.n} bias={np.round(f.bias, 2).tolist()} counts, rms |a|/g - 1 = {f.residual:.4f}")
    if gyro_method != "none":
        g = np.asarray(gyro_raw if gyro_raw is not None else raw, dtype=float)
        f, info = gyro_bias_static(g[:, 3:6], g[:, 0:3], g[:, 6:9])
        cal.gyro = SensorCalibration(bias=f.bias, matrix=cal.gyro.matrix, axis_map=cal.gyro.axis_map)
        report.append(f"gyro static mean: n={f.n} bias={np.round(f.bias, 3).tolist()} counts, noise rms {f.residual:.2f} counts, {info}")
    if mag_method != "none":
        f = mag_ellipsoid(raw[:, 6:9], mag_field_t)
        cal.mag = SensorCalibration(bias=f.bias, matrix=f.matrix, axis_map=cal.mag.axis_map)
        report.append(f"mag ellipsoid: n={f.n} hard iron={np.round(f.bias, 2).tolist()} counts, rms |m|/R - 1 = {f.residual:.4f}")
    return cal, report


def main(argv: list[str] | None = None) -> int:
    """``calibrate ...``: the SEN-10724; ``calibrate joints ...``: the gimbal pots (heli_interface.calibrate_joints)."""
    args = sys.argv[1:] if argv is None else list(argv)
    if args[:1] == ["joints"]:
        from heli_interface.calibrate_joints import main as joints_main

        return joints_main(args[1:])
    p = cli.ArgumentParser(prog="calibrate", description="SEN-10724 calibration from raw counts -> YAML for interface_node")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--bag", help="rosbag2 directory with raw counts")
    src.add_argument("--csv", help="CSV with columns ax..mz")
    src.add_argument("--serial", help="serial port: record live from the device")
    p.add_argument("--topic", default=RAW_COUNTS_TOPIC, help="raw counts topic in the bag")
    p.add_argument("--seconds", type=float, default=60.0, help="live recording length")
    p.add_argument("--gyro-bag", help="separate static recording for the gyro bias (bag)")
    p.add_argument("--gyro-csv", help="separate static recording for the gyro bias (CSV)")
    p.add_argument("--accel", choices=["ellipsoid", "max_min", "none"], default="ellipsoid")
    p.add_argument("--mag", choices=["ellipsoid", "none"], default="ellipsoid")
    p.add_argument("--gyro", choices=["static", "none"], default="static")
    p.add_argument("--mag-field-ut", type=float, default=0.0, help="local field magnitude (uT); 0: keep the datasheet gain")
    p.add_argument("--base", help="existing calibration YAML: axis maps and sensors not fitted are kept")
    p.add_argument("--output", "-o", required=True, help="YAML to write (key 'calibration')")
    a = p.parse_args(args)
    return cli.guard("calibrate", a.debug, lambda: _main(a))


def _main(a: argparse.Namespace) -> int:
    """0 written; 2 an input (file, port, data) it cannot use or a fit rejected (one line); 1 the output not written."""
    with cli.inputs():  # the readers' errors name the file / port
        if a.bag:
            raw = read_bag(a.bag, a.topic)
        elif a.csv:
            raw = read_csv(a.csv)
        else:
            raw = read_serial(a.serial, a.seconds)
        gyro_raw = read_bag(a.gyro_bag, a.topic) if a.gyro_bag else (read_csv(a.gyro_csv) if a.gyro_csv else None)
        base = Sen10724Calibration.load_yaml(a.base) if a.base else None
        cal, report = calibrate(raw, base, a.accel, a.mag, a.gyro, gyro_raw, a.mag_field_ut * 1e-6 if a.mag_field_ut else None)
    for line in report:
        print(line)
    src_name = a.bag or a.csv or a.serial
    try:
        cal.save_yaml(
            a.output, header="SEN-10724 calibration written by heli_interface calibrate\nsource: " + src_name + "\n" + "\n".join(report)
        )
    except OSError as e:
        raise cli.Failed(f"{a.output} not written: {e.strerror or e}") from None
    print(f"wrote {a.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
