"""The review's figures: PNGs in the spirit of thesis figs. 4.13-4.16 (references, responses,
rotor state, commands), 4.3-4.5 (gyro-only vs TRIAD vs the estimator vs truth) and the latency
histogram, from a loaded Run (matplotlib, Agg).

    names = plots(run, out_dir, unwritten)   # the PNGs written; failures noted in unwritten
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from heli_bringup import bagio
from heli_bringup import metrics as M
from heli_bringup.review_load import A, Run, estimator_type, seconds, truth_rpy
from heli_msgs_py import topics as T
from heli_msgs_py.channels import ACTUATOR_CHANNELS, AXES
from heli_msgs_py.units import DEG_PER_RAD


def _drop_partial(path: Path) -> None:
    """Remove what a failed write left of ``path`` (a torn file; on a full disk it frees its
    blocks); a symlink or device is left alone."""
    with contextlib.suppress(OSError):
        if path.is_file() and not path.is_symlink():
            path.unlink()


def write_output(path: Path, write: Callable[[Path], object], unwritten: dict[str, str]) -> bool:
    """``write(path)``; an OSError (ENOSPC, EFBIG, EIO, EACCES...) is noted in ``unwritten``
    (file name -> one line, bagio.describe_os_error) instead of raised. True if written."""
    try:
        write(path)
    except OSError as e:
        unwritten[path.name] = bagio.describe_os_error(e)
        _drop_partial(path)
        return False
    return True


def plots(run: Run, out_dir: Path, unwritten: dict[str, str] | None = None) -> list[str]:
    """Write the PNG figures whose data are in the bag; return the names of those written
    (a figure that cannot be written is noted in ``unwritten``: name -> why, and skipped)."""
    est_label = f"estimator ({estimator_type(run) or '?'})"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written: list[str] = []
    unwritten = {} if unwritten is None else unwritten
    tr = truth_rpy(run)
    ps = run.series.get(A(T.PID_STATE))

    def save(fig, name: str) -> None:
        fig.tight_layout()
        try:
            if write_output(out_dir / name, lambda path: fig.savefig(path, dpi=90), unwritten):
                written.append(name)
        finally:
            plt.close(fig)

    def stacked(n: int, height: float = 6.0):
        """``n`` panels one above the other on a shared t axis."""
        fig, axs = plt.subplots(n, 1, sharex=True, figsize=(8, height))
        return fig, np.atleast_1d(axs)

    def save_stacked(fig, axs, title: str, name: str) -> None:
        """A grid on every panel, t (s) under the last one, the title; written as ``name``."""
        for ax in axs:
            ax.grid(True)
        axs[-1].set_xlabel("t (s)")
        fig.suptitle(title)
        save(fig, name)

    refs = None
    if ps and len(ps):
        pst, _, pv = ps.arrays()
        idx = {n: i for i, n in enumerate(ps.names)}
        if all(f"{a}.reference" in idx for a in AXES):
            refs = (seconds(pst), np.stack([pv[:, idx[f"{a}.reference"]] for a in AXES], axis=1))
    if refs is not None:  # fig. 4.13
        fig, axs = stacked(3)
        for k, a in enumerate(AXES):
            axs[k].plot(refs[0], refs[1][:, k] * DEG_PER_RAD, "k")
            axs[k].set_ylabel(f"{a} ref (deg)")
        save_stacked(fig, axs, "Attitude references (cf. fig. 4.13)", "fig_4_13_references.png")
    att = run.series.get(A(T.ATTITUDE_RPY))
    if refs is not None or tr is not None:  # fig. 4.14
        fig, axs = stacked(3)
        for k, a in enumerate(AXES):
            if refs is not None:
                axs[k].plot(refs[0], refs[1][:, k] * DEG_PER_RAD, "k--", label="reference")
            if tr is not None:
                axs[k].plot(seconds(tr[0]), tr[1][:, k] * DEG_PER_RAD, "b", label="ground truth")
            if att and len(att):
                s, _, v = att.arrays()
                axs[k].plot(seconds(s), v[:, k] * DEG_PER_RAD, "r", lw=0.8, label=est_label)
            axs[k].set_ylabel(f"{a} (deg)")
        axs[0].legend(loc="best", fontsize=8)
        save_stacked(fig, axs, "Closed-loop response (cf. fig. 4.14)", "fig_4_14_response.png")
    rs = run.series.get(A(T.ROTOR_STATE))
    if rs and len(rs):  # fig. 4.15
        s, _, v = rs.arrays()
        n = v.shape[1]
        fig, axs = stacked(n, 1.6 * n + 1)
        for k in range(n):
            axs[k].plot(seconds(s), v[:, k])
            axs[k].set_ylabel(rs.names[k] if k < len(rs.names) else str(k), fontsize=8)
        save_stacked(fig, axs, "Rotor state (cf. fig. 4.15)", "fig_4_15_rotor_state.png")
    cmd = run.series.get(A(T.ACTUATOR_CMD))
    if cmd and len(cmd):  # fig. 4.16
        s, _, v = cmd.arrays()
        fig, axs = stacked(v.shape[1])
        labels = {"collective": "U_col", "lateral": "U_lat", "longitudinal": "U_lon", "pedal": "U_ped"}
        for k in range(v.shape[1]):
            name = cmd.names[k] if k < len(cmd.names) else ACTUATOR_CHANNELS[k]
            axs[k].plot(seconds(s), v[:, k])
            axs[k].set_ylabel(labels.get(name, name))
        save_stacked(fig, axs, "Controller commands (cf. fig. 4.16)", "fig_4_16_commands.png")
    sources = [(T.GYRO_RPY, "gyro only (cf. fig. 4.3)", "g"), (T.TRIAD_RPY, "TRIAD (cf. fig. 4.4)", "m"),
               (T.ATTITUDE_RPY, f"{est_label} (cf. fig. 4.5)", "r")]
    present = [(A(tp), lab, c) for tp, lab, c in sources if run.series.get(A(tp)) and len(run.series[A(tp)])]
    if present:  # figs. 4.3-4.5
        fig, axs = stacked(3)
        for k, a in enumerate(AXES):
            for tp, lab, c in present:
                s, _, v = run.series[tp].arrays()
                axs[k].plot(seconds(s), v[:, k] * DEG_PER_RAD, c, lw=0.8, label=lab)
            if tr is not None:
                axs[k].plot(seconds(tr[0]), tr[1][:, k] * DEG_PER_RAD, "k", lw=1.0, label="ground truth")
            axs[k].set_ylabel(f"{a} (deg)")
        axs[0].legend(loc="best", fontsize=7)
        save_stacked(fig, axs, "Attitude estimators vs truth (cf. figs. 4.3-4.5)", "fig_4_3_to_4_5_estimators.png")
    imu = run.series.get(A(T.IMU_RAW))
    if imu and len(imu) and cmd and len(cmd):
        sst, sl, _ = imu.arrays()
        cst, cl, _ = cmd.arrays()
        lat = M.latencies(cst, cl, sst, sl) * 1e3
        if lat.size:
            fig, ax = plt.subplots(figsize=(7, 3.5))
            ax.hist(lat, bins=60)
            ax.set_xlabel("sensor-to-command latency (ms, DDS send times)")
            ax.set_ylabel("commands")
            ax.grid(True)
            save(fig, "latency.png")
    return written
