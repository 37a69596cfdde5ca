"""``calibrate joints``: the gimbal pots and the IMU board's mounting from one recorded sweep (issue 23).

    calibrate joints --serial /dev/ttyACM0 --seconds 150 --record sweep.csv --imu-calibration cal.yaml -o joints.yaml
    calibrate joints --csv sweep.csv --imu-calibration cal.yaml --field-heading-deg 0 -o joints.yaml
    calibrate joints --simulate SEED [--pot-errors] [--record sweep.csv] -o joints.yaml

Live (``--serial``): sends ``#JOINTS n`` and records the sample lines with their ADC fields (hold
the gimbal still ~1 s at each pose over the pitch x roll travel, turn yaw between some of them);
``--record`` keeps them as CSV (columns ``t, ax..mz, A0..``). The fit is
heli_interface.joint_calibration; the output is an interface_node params file with the
``joints.*`` calibration (key ``/**``) and the residual report as its header. Exit 2: unusable
input (file, too few rest poses); 1: the output not written.

``--simulate SEED``: the sweep of the simulated rig instead of a recorded one
(heli_msgs_py.pot_sweep.simulate_sweep: 49 rest poses, the simulated SEN-10724, the board square on
the fork), its pots those of plant_node / hil_node / firmware_emulator with ``seed`` SEED: nominal,
or with ``--pot-errors`` their seeded errors (``pot_errors:=true``). The calibration the simulated
rig's interface (or plant) then takes, as a user's after a real sweep (heli_interface README).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import math
import time
from pathlib import Path

import numpy as np

from heli_interface.joint_calibration import JointCalibrationResult, Sweep, calibrate_joints
from heli_msgs_py import cli
from heli_msgs_py.joints import parse_chain
from heli_msgs_py.sen10724 import RAW_FIELDS, Sen10724Calibration

CSV_MAX_BYTES = 64 << 20
ADC_COLUMNS = ("A0", "A1", "A2")


def read_sweep_csv(path: str | Path, n_fields: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (N,), raw (N, 9), adc (N, n)) from a sweep CSV; ValueError naming the file."""
    from heli_msgs_py.yaml_file import read_text

    reader = csv.DictReader(io.StringIO(read_text(path, CSV_MAX_BYTES), newline=""))
    want = ("t", *RAW_FIELDS, *ADC_COLUMNS[:n_fields])
    missing = [k for k in want if k not in (reader.fieldnames or [])]
    if missing:
        raise ValueError(f"{path}: no column(s) {', '.join(missing)} in the header")
    try:
        rows = np.array([[float(r[k]) for k in want] for r in reader], dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: a row that is not numbers ({e})") from None
    rows = rows.reshape(-1, len(want))
    return rows[:, 0], rows[:, 1:10], rows[:, 10:]


def write_sweep_csv(path: str | Path, t: np.ndarray, raw: np.ndarray, adc: np.ndarray) -> None:
    """The CSV :func:`read_sweep_csv` reads."""
    n = adc.shape[1]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", *RAW_FIELDS, *ADC_COLUMNS[:n]])
        for k in range(len(t)):
            w.writerow([f"{t[k]:.6f}", *(int(x) for x in raw[k]), *(int(x) for x in adc[k])])


def read_serial_sweep(port: str, seconds: float, n_fields: int, baud: int = 115200) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Record ``seconds`` live: '#JOINTS n' first, then every sample line with all n ADC fields."""
    from heli_interface.protocol import JOINTS_LINE, ParseError, parse_sample_fields
    from heli_interface.serial_backend import SerialLink

    link = SerialLink(port, baud)
    t, raw, adc = [], [], []
    end = time.monotonic() + seconds
    try:
        if not link.try_open():
            raise OSError(f"cannot open {port}")
        link.write_line(JOINTS_LINE % n_fields + b"\n")
        while time.monotonic() < end:
            for ln in link.poll():
                with contextlib.suppress(ParseError):
                    r, a = parse_sample_fields(ln.data, n_fields)
                    if len(a) == n_fields:
                        t.append(ln.t_done_ns / 1e9)
                        raw.append(r)
                        adc.append(a)
    finally:
        link.close()
    return np.array(t, dtype=float), np.array(raw, dtype=float).reshape(-1, 9), np.array(adc, dtype=float).reshape(-1, n_fields)


def write_params(path: str | Path, res: JointCalibrationResult, chain: str, header: list[str]) -> None:
    """interface_node params file (``/**: ros__parameters: joints.*``) with ``header`` as comments."""
    import yaml

    body = {"/**": {"ros__parameters": {"joints.chain": chain, **res.params()}}}
    text = "".join(f"# {h}\n" for h in header) + yaml.safe_dump(body, sort_keys=False, default_flow_style=None)
    Path(path).write_text(text)


def _simulated_sweep(seed: int, pot_errors: bool, n_fields: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(t, raw SEN-10724 counts, ADC counts, field heading rad) of the simulated rig's sweep (module docstring)."""
    from heli_msgs_py.joints import ADC_JOINTS
    from heli_msgs_py.pot_sim import PotTruth, draw_truths
    from heli_msgs_py.pot_sweep import simulate_sweep

    truths = draw_truths(seed) if pot_errors else {n: PotTruth() for n in ADC_JOINTS}
    sw = simulate_sweep(truths, np.eye(3), seed=seed)
    return sw.t, sw.raw, sw.adc[:, :n_fields], sw.field_heading_rad


def main(argv: list[str] | None = None) -> int:
    p = cli.ArgumentParser(prog="calibrate joints", description="gimbal pots + IMU board mounting from one sweep -> interface_node params")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--csv", help="recorded sweep: columns t, ax..mz, A0..")
    src.add_argument("--serial", help="serial port: record the sweep live")
    src.add_argument("--simulate", type=int, metavar="SEED", help="a simulated sweep of the simulated rig's pots (seed SEED)")
    p.add_argument("--pot-errors", action="store_true", help="--simulate: the pots with their seeded errors (else nominal)")
    p.add_argument("--seconds", type=float, default=150.0, help="live recording length, s")
    p.add_argument("--record", help="live: also write the sweep as CSV")
    p.add_argument("--fields", type=int, choices=(2, 3), default=3, help="pots: 2 = pitch, roll; 3 = and yaw")
    p.add_argument("--imu-calibration", help="SEN-10724 calibration YAML (key 'calibration'); default: datasheet gains")
    p.add_argument("--field-heading-deg", type=float, default=0.0,
                   help="heading of the horizontal earth field in the rig frame, deg CCW from the rig's x (0: x points to magnetic north)")
    p.add_argument("--order", type=int, default=3, choices=range(1, 6), metavar="1..5", help="polynomial order of the pots")
    p.add_argument("--chain", default="yaw,pitch,roll", help="joints.chain of the rig (base first)")
    p.add_argument("--output", "-o", required=True, help="params YAML to write")
    a = p.parse_args(argv)
    return cli.guard("calibrate joints", a.debug, lambda: _main(a))


def _main(a: argparse.Namespace) -> int:
    with cli.inputs():
        chain = parse_chain(a.chain)
        cal = Sen10724Calibration.load_yaml(a.imu_calibration) if a.imu_calibration else Sen10724Calibration()
        heading = math.radians(a.field_heading_deg)
        if a.csv:
            t, raw, adc = read_sweep_csv(a.csv, a.fields)
        elif a.simulate is not None:
            t, raw, adc, heading = _simulated_sweep(a.simulate, a.pot_errors, a.fields)
            if a.record:
                write_sweep_csv(a.record, t, raw, adc)
        else:
            t, raw, adc = read_serial_sweep(a.serial, a.seconds, a.fields)
            if a.record:
                write_sweep_csv(a.record, t, raw, adc)
        gyro, accel, mag = cal.raw_to_si(raw)
        res = calibrate_joints(Sweep(t, gyro, accel, mag, adc), chain, a.order, heading)
    report = res.report()
    for line in report:
        print(line)
    source = a.csv or a.serial or f"simulated sweep, seed {a.simulate}, {'seeded pot errors' if a.pot_errors else 'nominal pots'}"
    header = ["gimbal pot calibration written by heli_interface 'calibrate joints'", f"source: {source}", *report]
    try:
        write_params(a.output, res, ",".join(chain), header)
    except OSError as e:
        raise cli.Failed(f"{a.output} not written: {e.strerror or e}") from None
    print(f"wrote {a.output}")
    return 0
