"""interface_node as a real process on a pty fed by the firmware emulator (issue 5), and the same
tests against the rig's firmware in simavr (hil_node, issue 22: the ``device`` parameter).

Emulator-only (they rely on its switches): the truth comparison of part 1 of
test_truth_commands_failsafe_latch_and_shutdown (--log-truth, --no-noise, --board-cal) and
test_corrupted_lines_counted_exactly_with_unsigned_counts_and_calibrate_yaml (--corrupt-fraction,
--unsigned, --max-samples). Everything else runs against both devices."""

from __future__ import annotations

import csv
import json
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import Imu, MagneticField
from std_srvs.srv import Trigger

from harness import executable, ros_env, wait_for
from heli_interface import actuators as act
from heli_interface import calibrate as cb
from heli_msgs_py import actuator_limits, topics
from heli_msgs_py.convert import command_msg, imu_to_numpy, mag_to_numpy
from heli_msgs_py.diagnostics import values_of
from heli_msgs_py.sen10724 import RAW_FIELDS, Sen10724Calibration
from heli_msgs_py.sen10724_sim import SimulatedSen10724
from heli_msgs_py.units import G0

pytestmark = pytest.mark.node
NEUTRAL = "00.0050.0050.0050.0050.00"  # ESC idle, every servo at its 90 deg centre
CMD_RE = re.compile(r"^(\d\d\.\d\d){5}$")
FIELD = np.array([1.9e-5, 0.0, -1.4e-5])  # the emulator trajectory's reference field


def board() -> Sen10724Calibration:
    """The board's true imperfections (thesis tables 4.3-4.5, eq. 4.3) and an axis flip."""
    cal = Sen10724Calibration.from_dict(
        {
            "accel": {"bias": [-5.5, -39.0, -9.5], "scale": [0.0034, 0.0036, 0.0038]},
            "gyro": {"bias": [-22.07, 44.913, -4.195], "axis_map": ["x", "-y", "-z"]},
            "mag": {
                "bias": [77.3798, 161.385, -144.782],
                "matrix": [0.83181, 0.00763019, -0.019307, 0.00763019, 0.884438, -0.0228394, -0.019307, -0.0228394, 0.992902],
            },
        }
    )
    return cal


def read_csv(path: Path) -> list[dict[str, str]]:
    """Rows of a CSV log; of a command log (cmds.csv / rx.csv) only the command lines: the rig
    firmware's own host lines (status 'arm' = REARM_LINE, 'other' '#') are the board protocol's."""
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [r for r in csv.DictReader(f) if r.get("status") not in ("arm", "other")]


def arm_lines(path: Path) -> int:
    """REARM_LINEs the device received (simavr's rx.csv; the emulator logs none)."""
    with open(path, newline="") as f:
        return sum(1 for r in csv.DictReader(f) if r.get("status") == "arm")


def latest_status(diags: list, suffix: str) -> dict[str, str] | None:
    for arr in reversed(list(diags)):
        for st in arr.status:
            if st.name.endswith(suffix):
                return values_of(st)
    return None


def truth_table(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows = [r for r in read_csv(path) if r["kind"] == "ok"]
    raw = np.array([[int(r[k]) for k in RAW_FIELDS] for r in rows])
    si = np.array([[float(r[k]) for k in ("wx", "wy", "wz", "fx", "fy", "fz", "bx", "by", "bz")] for r in rows])
    return np.array([int(r["index"]) for r in rows]), raw, si


def emulator(procs, tmp: Path, *args: str, name: str = "emulator"):
    return procs.node(
        "heli_interface",
        "firmware_emulator",
        name=name,
        args=[
            "--link",
            str(tmp / "tty"),
            "--stats",
            str(tmp / "stats.json"),
            "--log-commands",
            str(tmp / "cmds.csv"),
            "--log-truth",
            str(tmp / "truth.csv"),
            *args,
        ],
    )


def simavr(procs, tmp: Path, name: str = "hil"):
    """The rig's firmware .elf in simavr behind a pty (hil_node): its rx.csv has the emulator's
    --log-commands columns, its stats.json the emulator's reopen times and counts."""
    return procs.node("heli_model_sim", "hil_node", "-p", f"link:={tmp / 'tty'}", "-p", f"log_dir:={tmp}",
                      "-p", "diagnostics_period:=0.25", name=name)


DEVICES = ("emulator", "simavr")


def device(procs, tmp: Path, kind: str, *emulator_args: str):
    """Start the device ``kind`` on tmp/tty; returns (process, command log path)."""
    if kind == "simavr":
        return simavr(procs, tmp), tmp / "rx.csv"
    return emulator(procs, tmp, *emulator_args), tmp / "cmds.csv"


def stats(tmp: Path) -> dict:
    try:
        return json.loads((tmp / "stats.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def _check_truth(tmp_path: Path, probe, imus: list, mags: list) -> None:
    """Part 1 of test_truth_commands_failsafe_latch_and_shutdown (the emulator's truth log)."""
    _, _, si = truth_table(tmp_path / "truth.csv")
    cal = board()
    tol = [0.5 * np.abs(s.full).sum(axis=1).max() * 1.01 for s in (cal.gyro, cal.accel, cal.mag)]
    with probe.lock:
        got_imu = list(imus[-60:-5])
        mag_by_stamp = {mag_to_numpy(m)[0]: m for m in mags}
    got_mag = [mag_by_stamp.get(imu_to_numpy(m)[0]) for m in got_imu]
    assert all(m is not None for m in got_mag)  # every Imu has its MagneticField with the same stamp

    def quanta(i: int, k: int) -> float:
        _, g, a = imu_to_numpy(got_imu[i])
        b = mag_to_numpy(got_mag[i])[1]
        return max(np.abs(si[k, 0:3] - g).max() / tol[0], np.abs(si[k, 3:6] - a).max() / tol[1], np.abs(si[k, 6:9] - b).max() / tol[2])

    k0 = int(np.argmin([quanta(0, k) for k in range(len(si))]))
    # the published samples are consecutive truth samples (none lost or reordered), each within quantisation
    offsets = [
        o
        for o in range(max(0, k0 - 3), k0 + 4)
        if o + len(got_imu) <= len(si) and all(quanta(i, o + i) <= 1.0 for i in range(len(got_imu)))
    ]
    assert offsets, "published samples are not the truth within quantisation"
    m0 = got_imu[0]
    assert m0.header.frame_id == "imu_test" and got_mag[0].header.frame_id == "imu_test"
    assert m0.orientation_covariance[0] == -1.0
    assert m0.linear_acceleration_covariance[0] == pytest.approx(0.05**2) and m0.angular_velocity_covariance[4] == pytest.approx(1e-4)
    assert got_mag[0].magnetic_field_covariance[8] == pytest.approx(1.6e-13)


@pytest.mark.parametrize("kind", DEVICES)
def test_truth_commands_failsafe_latch_and_shutdown(procs, probe, tmp_path, kind):
    board().save_yaml(tmp_path / "board.yaml")
    _, cmds = device(procs, tmp_path, kind, "--no-noise", "--board-cal", str(tmp_path / "board.yaml"))
    wait_for(lambda: (tmp_path / "tty").exists(), 20, "pty link")
    node = procs.node(
        "heli_interface",
        "interface_node",
        "-p",
        f"serial.port:={tmp_path / 'tty'}",
        "-p",
        f"calibration_file:={tmp_path / 'board.yaml'}",
        "-p",
        "frame_id:=imu_test",
        "-p",
        "linear_acceleration_stddev:=0.05",
        "-p",
        "angular_velocity_stddev:=0.01",
        "-p",
        "magnetic_field_stddev:=4.0e-7",
        "-p",
        "esc.arm_s:=0.1",
        "-p",
        "esc.ramp_per_s:=5.0",
        "-p",
        "diagnostics_period_s:=0.25",
    )
    imus = probe.collect(Imu, topics.IMU_RAW)
    mags = probe.collect(MagneticField, topics.MAG)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    pub = probe.publisher(type(command_msg(0, [0, 0, 0, 0])), topics.ACTUATOR_CMD)
    u = [0.1, 0.2, -0.3, 0.05]
    ctl = {"send": True, "sent": 0}

    def controller(m: Imu) -> None:  # answers each sample, stamped with the sample's stamp
        if ctl["send"]:
            pub.publish(command_msg(imu_to_numpy(m)[0], u))
            ctl["sent"] += 1

    probe.node.create_subscription(Imu, topics.IMU_RAW, controller, 10)
    wait_for(lambda: len(imus) >= 80 and len(mags) >= 80, 30, "80 Imu + MagneticField samples")

    # 1. Imu / MagneticField = the emulator's truth within quantisation (noise off, exact board
    # calibration): emulator-only (--log-truth, --no-noise, --board-cal)
    if kind == "emulator":
        _check_truth(tmp_path, probe, imus, mags)
    # 2. the device receives correctly formatted commands with the mapped values (ESC armed and ramped)
    mapper = act.from_params({}, actuator_limits.load())
    out = mapper.map(u, 0.5)
    want = "".join(f"{min(out.percent[c], 99.99):05.2f}" for c in act.DEFAULT_WIRE_ORDER)
    cleared = {"trips": 0}
    clears = {"n": 0}

    def clear():
        clears["n"] += 1
        return probe.call(Trigger, f"{topics.NAMESPACE}/{topics.INTERFACE_NODE}/clear_failsafe", Trigger.Request())

    def commanded() -> bool:
        if any(r["line"] == want for r in read_csv(cmds)):
            return True
        fs = latest_status(diags, ": fail-safe") or {}
        if fs.get("state") == "tripped" and int(fs["trips"]) > cleared["trips"]:
            # the probe answering in this test process fell > 3 samples behind once (this VM's
            # scheduler wakes a 50 Hz loop up to 60 ms late): a correct trip, cleared to go on
            cleared["trips"] = int(fs["trips"])
            clear()
        return False

    wait_for(commanded, 20, f"command line {want}")
    rows = read_csv(cmds)
    assert all(CMD_RE.match(r["line"]) and r["status"] == "ok" for r in rows)
    t = wait_for(lambda: (latest_status(diags, ": timing") or {}).get("on_time_share") and latest_status(diags, ": timing"), 10, "timing")
    assert float(t["commands_total"]) > 0 and 0.0 <= float(t["on_time_share"]) <= 1.0 and float(t["latency_ms_max"]) > 0

    # 3. commands stop -> fail-safe reaches the device after failsafe.timeout_samples (5) sample periods
    ctl["send"] = False
    wait_for(lambda: (rows := read_csv(cmds)) and rows[-1]["line"] == NEUTRAL, 10, "fail-safe line")
    rows = read_csv(cmds)
    last_cmd = max(i for i, r in enumerate(rows) if r["line"] == want)
    first_fs = next(i for i in range(last_cmd, len(rows)) if rows[i]["line"] == NEUTRAL)
    gap = int(rows[first_fs]["last_sample_index"]) - int(rows[last_cmd]["last_sample_index"])
    # node side: tripped on the command watchdog (100 ms of wall time without a valid command)
    fs = wait_for(lambda: (x := latest_status(diags, ": fail-safe")) and x["state"] == "tripped" and x, 5, "tripped state")
    if kind == "simavr" and fs["reason"].startswith("no valid sample"):
        # hil_node (the AVR and the plant in one process) stalled >= 100 ms in a host CPU stall just
        # as the commands stopped, so the sample watchdog, checked first, tripped before the command
        # one (seen once in 936 in a CI run): a correct trip of the same fail-safe, named by cause
        assert int(fs["trips.sample_timeout"]) >= 1, fs
        # the AVR stood still through the stall (no samples, so no commands either): the fail-safe lines
        # are the first the board reads after it, at the same sample index as the last command (seen
        # in a CI run: 330 ms of wall time, 8 fail-safe lines queued at one AVR cycle), >= 100 ms later
        wall = float(rows[first_fs]["wall_time"]) - float(rows[last_cmd]["wall_time"])
        assert wall >= 0.1 and 0 <= gap <= 9, (wall, gap)
        print(f"tripped on the sample watchdog first (host stall of {wall * 1e3:.0f} ms): {fs['reason']}")
    else:
        assert fs["reason"].startswith("no valid command") and int(fs["trips.command_timeout"]) >= 1, fs
        # device side: 5 sample periods on a quiet host; a late last command or host / emulator
        # scheduling lag on this shared 2-core machine moves it by a few
        assert 3 <= gap <= 9, f"fail-safe {gap} sample periods after the last command"
    print(f"fail-safe reached the device {gap} sample periods after the last command")

    # 4. commands resume: latched, servos stay neutral until ~/clear_failsafe
    n_rows = len(rows)
    sent0 = ctl["sent"]
    ctl["send"] = True
    wait_for(lambda: ctl["sent"] >= sent0 + 15, 10, "15 resumed commands")
    wait_for(lambda: int((latest_status(diags, ": fail-safe") or {}).get("ignored_while_latched", 0)) >= 10, 10, "ignored commands")
    assert all(r["line"] == NEUTRAL for r in read_csv(cmds)[n_rows:])
    # the rig firmware is armed only by an operator's action (each clear; the emulator has no board state)
    assert arm_lines(cmds) == (clears["n"] if kind == "simavr" else 0)
    res = clear()
    assert res.success
    if kind == "simavr":  # the operator's clear re-arms the board too
        assert "board re-armed" in res.message
        wait_for(lambda: arm_lines(cmds) == clears["n"], 5, "the re-arm line")
    trips = int(latest_status(diags, ": fail-safe")["trips"])

    def live() -> bool:
        if read_csv(cmds)[-1]["line"] == want:
            return True
        fs = latest_status(diags, ": fail-safe") or {}
        if fs.get("state") == "tripped" and int(fs["trips"]) > trips:
            # a legitimate re-trip: on this loaded shared machine a command can be > 3 samples late; clear again
            clear()
        return False

    wait_for(live, 20, "outputs resumed after clear (re-armed ESC)")
    after = [r["line"] for r in read_csv(cmds)[n_rows:]]
    first_live = next(i for i, line in enumerate(after) if line != NEUTRAL)
    assert after[first_live].startswith("00.00") and after[first_live] != NEUTRAL  # servos live, ESC still arming at idle

    # 5. SIGTERM: the fail-safe is the last thing the device receives
    node.signal(signal.SIGTERM)
    assert node.wait(10) == 0
    assert read_csv(cmds)[-1]["line"] == NEUTRAL


def test_corrupted_lines_counted_exactly_with_unsigned_counts_and_calibrate_yaml(procs, probe, tmp_path):
    # calibration from a rosbag of raw counts through the `calibrate` executable
    rot = Rotation.random(2000, random_state=3)
    truth_board = board()
    raw = SimulatedSen10724(truth_board, seed=3).sample_batch(
        0.02, np.zeros((2000, 3)), rot.inv().apply([0, 0, G0]), rot.inv().apply(FIELD)
    )
    static = SimulatedSen10724(truth_board, seed=4).sample_batch(
        0.02, np.zeros((500, 3)), np.tile([0, 0, G0], (500, 1)), np.tile(FIELD, (500, 1))
    )
    cb.write_bag(tmp_path / "sweep", raw)
    cb.write_bag(tmp_path / "static", static)
    axes = Sen10724Calibration.from_dict({"gyro": {"axis_map": ["x", "-y", "-z"]}})
    axes.save_yaml(tmp_path / "axes.yaml")
    subprocess.run(
        [
            executable("heli_interface", "calibrate"),
            "--bag",
            tmp_path / "sweep",
            "--gyro-bag",
            tmp_path / "static",
            "--mag-field-ut",
            f"{np.linalg.norm(FIELD) * 1e6:.4f}",
            "--base",
            tmp_path / "axes.yaml",
            "-o",
            tmp_path / "cal.yaml",
        ],
        check=True,
        env=ros_env(0),
        timeout=60,
        capture_output=True,
    )
    fitted = Sen10724Calibration.load_yaml(tmp_path / "cal.yaml")

    truth_board.save_yaml(tmp_path / "board.yaml")
    emulator(
        procs,
        tmp_path,
        "--no-noise",
        "--unsigned",
        "--corrupt-fraction",
        "0.1",
        "--max-samples",
        "300",
        "--seed",
        "7",
        "--board-cal",
        str(tmp_path / "board.yaml"),
    )
    wait_for(lambda: (tmp_path / "tty").exists(), 10, "pty link")
    imus = probe.collect(Imu, topics.IMU_RAW)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    procs.node(
        "heli_interface",
        "interface_node",
        "-p",
        f"serial.port:={tmp_path / 'tty'}",
        "-p",
        f"calibration_file:={tmp_path / 'cal.yaml'}",
        "-p",
        "diagnostics_period_s:=0.25",
    )

    def done():
        v = latest_status(diags, ": link")
        return v if v and int(v["samples_ok"]) + int(v["parse_errors"]) >= 300 else None

    link = wait_for(done, 30, "300 lines processed")
    st = stats(tmp_path)
    wait_for(lambda: stats(tmp_path).get("samples_sent") == 300, 5, "emulator stats")
    st = stats(tmp_path)
    assert st["corrupted"] >= 15  # ~10 % of 300
    assert int(link["parse_errors"]) == st["corrupted"]
    assert int(link["samples_ok"]) == 300 - st["corrupted"]
    kinds = {k.split(".", 1)[1]: int(v) for k, v in link.items() if k.startswith("parse_error.")}
    assert sum(kinds.values()) == st["corrupted"] and len(kinds) >= 4

    # every published sample is the fitted YAML applied to a sent (unsigned on the wire) sample; and near the truth
    _, traw, tsi = truth_table(tmp_path / "truth.csv")
    conv = np.hstack(fitted.raw_to_si(traw))
    with probe.lock:
        got = list(imus)
    assert len(got) >= 50  # (the probe may match the node's publisher late on a loaded machine)
    for m in got:
        _, g, a = imu_to_numpy(m)
        d = np.abs(conv[:, 0:6] - np.concatenate([g, a])).max(axis=1)
        k = int(np.argmin(d))
        assert d[k] < 1e-9
        assert np.linalg.norm(a - tsi[k, 3:6]) < 0.02 * G0  # fit + quantisation
        assert np.linalg.norm(g - tsi[k, 0:3]) < 0.01


@pytest.mark.parametrize("kind", DEVICES)
def test_reopen_recovery_and_namespace_remap(procs, probe, tmp_path, kind):
    emu, _ = device(procs, tmp_path, kind, "--reopen-gap", "0.5")
    wait_for(lambda: (tmp_path / "tty").exists(), 20, "pty link")
    arrivals: list[float] = []
    probe.node.create_subscription(Imu, "/rig_b/imu/data_raw", lambda m: arrivals.append(time.time()), 10)
    diags = probe.collect(DiagnosticArray, topics.DIAGNOSTICS)
    node = procs.node(
        "heli_interface",
        "interface_node",
        "-r",
        "__ns:=/rig_b",
        "-p",
        f"serial.port:={tmp_path / 'tty'}",
        "-p",
        "diagnostics_period_s:=0.25",
    )
    wait_for(lambda: len(arrivals) >= 10, 20, "samples before the fault")
    emu.signal(signal.SIGUSR1)  # the device vanishes (pty closed, link removed) and comes back after 0.5 s (both devices)
    wait_for(lambda: stats(tmp_path).get("reopens") == 1, 20, "emulator reopen")
    t_back = stats(tmp_path)["reopen_wall_times"][0]
    t_gone = stats(tmp_path)["close_wall_times"][0]
    assert any(t < t_gone for t in arrivals)
    first = wait_for(lambda: next((t for t in arrivals if t > t_back), None), 5, "a sample after the reopen")
    assert first - t_back < 2.0, f"recovered {first - t_back:.2f} s after the device came back"
    v = wait_for(lambda: (x := latest_status(diags, ": link")) and int(x.get("reopens", 0)) >= 1 and x, 5, "reopen in /diagnostics")
    assert int(v["disconnects"]) >= 1 and v["open"] == "True"
    assert node.alive()
    print(f"reopen recovery {first - t_back:.3f} s after the device reappeared ({first - t_gone:.3f} s after it vanished)")
