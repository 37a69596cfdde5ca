"""report.md of a fit: parameter table (95 % intervals), correlations, identifiability, plots."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from heli_model_sim.model_params import ModelParams
from heli_msgs_py.channels import AXES
from heli_msgs_py.quaternion import to_euler_zyx
from heli_sysid import parameters as P
from heli_sysid.fit import FitResult
from heli_sysid.predict import rms_deg, windows
from heli_sysid.recording import Recording

IDENTIFIED_REL_CI = 0.10  # "identified": fitted and the 95 % interval within +-10 % of the value


def status(res: FitResult, key: str) -> str:
    """identified / fitted (weak) / held at prior, with the reason."""
    if key in res.held:
        return f"held at prior ({res.held[key]})"
    aliased = [h for h, al in res.aliases.items() if any(a == key for a, _ in al)]
    rel = res.ci95[key] / abs(res.value[key]) if res.value[key] else np.inf
    if aliased:
        return f"fitted relative to held {', '.join(aliased)} (not identified alone)"
    return "identified" if rel < IDENTIFIED_REL_CI else f"fitted, weak (+-{100 * rel:.0f} %)"


def identified(res: FitResult) -> list[str]:
    """The parameters reported identifiable."""
    return [k for k in res.fitted if status(res, k) == "identified"]


def _plots(out: Path, rec: Recording, twin: ModelParams, prior: ModelParams, horizon: float) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, qp, wp = windows(rec, twin, horizon)
    _, q0, _ = windows(rec, prior, horizon)
    idx = np.round((t - rec.t[0]) / 0.02).astype(int).ravel()
    tt = t.ravel()
    meas = np.degrees(to_euler_zyx(rec.attitude[idx], check=False))
    pred = np.degrees(to_euler_zyx(qp.reshape(-1, 4), check=False))
    pri = np.degrees(to_euler_zyx(q0.reshape(-1, 4), check=False))
    figs = []
    fig, ax = plt.subplots(3, 2, figsize=(13, 9), sharex=True)
    for i, a in enumerate(AXES):
        for j in range(t.shape[0]):
            sl = slice(j * t.shape[1], (j + 1) * t.shape[1])
            ax[i, 0].plot(tt[sl], meas[sl, i], "k", lw=0.8, label="measured (attitude)" if j == 0 else None)
            ax[i, 0].plot(tt[sl], pred[sl, i], "C0", lw=0.8, label="twin" if j == 0 else None)
            ax[i, 0].plot(tt[sl], pri[sl, i], "C3", lw=0.5, alpha=0.6, label="prior" if j == 0 else None)
            ax[i, 1].plot(tt[sl], np.degrees(rec.gyro[idx[sl], i]), "k", lw=0.8, label="gyro" if j == 0 else None)
            ax[i, 1].plot(tt[sl], np.degrees(wp.reshape(-1, 3)[sl, i]), "C0", lw=0.8, label="twin" if j == 0 else None)
        ax[i, 0].set_ylabel(f"{a} (deg)")
        ax[i, 1].set_ylabel(f"{a} rate (deg/s)")
    ax[0, 0].legend(loc="upper right", fontsize=8)
    ax[0, 1].legend(loc="upper right", fontsize=8)
    ax[2, 0].set_xlabel("t (s)")
    ax[2, 1].set_xlabel("t (s)")
    fig.suptitle(f"{rec.source}: measured vs predicted, open loop over {horizon:.0f} s windows from the measured state")
    fig.tight_layout()
    fig.savefig(out / "prediction.png", dpi=90)
    plt.close(fig)
    figs.append("prediction.png")
    fig, ax = plt.subplots(3, 1, figsize=(13, 6), sharex=True)
    e = np.angle(np.exp(1j * np.radians(pred - meas)))
    for i, a in enumerate(AXES):
        ax[i].plot(tt, np.degrees(e[:, i]), ".", ms=1)
        ax[i].set_ylabel(f"{a} residual (deg)")
    ax[2].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(out / "residuals.png", dpi=90)
    plt.close(fig)
    figs.append("residuals.png")
    return figs


def write_report(out: Path, res: FitResult, base: ModelParams, recs: Sequence[Recording], bags: Sequence[str], model_file: str,
                 wall_s: float, horizon: float = 2.0) -> None:
    """DIR/report.md + PNGs."""
    twin = res.params(base)
    lines = ["# sysid report\n", f"Bags: {', '.join(bags)}. Prior: {model_file}. Wall time {wall_s:.1f} s "
             f"({res.iterations} residual evaluations).\n",
             f"Fit: {len(res.fitted)} parameters fitted, {len(res.held)} held at their prior. Residual RMS: attitude "
             f"{res.rms_att_deg:.3f} deg, rates {res.rms_rate:.4f} rad/s (1 s shooting segments).\n",
             "## Parameters\n", "| parameter | what | unit | prior | fitted | 95 % interval | status |", "|---|---|---|---|---|---|---|"]
    for k in res.keys:
        c = P.BY_KEY[k]
        ci = f"+-{res.ci95[k]:.3g} ({100 * res.ci95[k] / abs(res.value[k]):.1f} %)" if k in res.ci95 else "-"
        lines.append(f"| {k} | {c.what} | {c.unit} | {res.prior[k]:.5g} | {res.value[k]:.5g} | {ci} | {status(res, k)} |")
    for name, why in P.NOT_IN_MODEL.items():
        lines.append(f"| ({name}) | {why} | | | | | not a model parameter |")
    lines.append("\nIdentified = fitted, 95 % interval < 10 % of the value and not aliased with a held parameter. Held parameters "
                 "keep their prior; where the data tie a held one to fitted ones (alias coefficient > 0.1) those are fitted "
                 "*relative to it*.\n")
    if res.aliases:
        lines.append("## Not separable\n")
        for h, al in res.aliases.items():
            lines.append(f"- {h}: {res.held.get(h, '')}; moves with " + (", ".join(f"{a} ({c:+.2f})" for a, c in al) or "nothing fitted"))
        lines.append("")
    if res.corr.size:
        lines.append("## Correlations of the fitted set (|r| > 0.8)\n")
        pairs = [(res.fitted[i], res.fitted[j], res.corr[i, j]) for i in range(len(res.fitted)) for j in range(i + 1, len(res.fitted))
                 if abs(res.corr[i, j]) > 0.8]
        lines += [f"- {a} / {b}: {r:+.3f}" for a, b, r in sorted(pairs, key=lambda t: -abs(t[2]))] or ["- none"]
        lines.append("\nFull matrix: correlations.csv.\n")
        np.savetxt(out / "correlations.csv", res.corr, delimiter=",", header=",".join(res.fitted), fmt="%.4f")
    lines.append(f"## Prediction ({horizon:.0f} s open-loop windows from the measured state)\n")
    lines.append("| bag | reference | twin roll/pitch/yaw RMS (deg) | prior roll/pitch/yaw RMS (deg) |")
    lines.append("|---|---|---|---|")
    for b, r in zip(bags, recs, strict=True):
        ref = "ground_truth" if r.truth_q is not None else "attitude"
        tw, pr = rms_deg(r, twin, horizon), rms_deg(r, base, horizon)
        lines.append(f"| {b} | {ref} | {' / '.join(f'{x:.2f}' for x in tw)} | {' / '.join(f'{x:.2f}' for x in pr)} |")
    figs = _plots(out, recs[0], twin, base, horizon)
    lines.append("")
    lines += [f"![{f}]({f})" for f in figs]
    lines.append("\nIntervals: s^2 (J^T J)^-1 with the segments' initial states projected out, inflated for the residuals' "
                 "lag-1 autocorrelation (rho = see fit); they assume the model structure is right.\n")
    (out / "report.md").write_text("\n".join(lines) + "\n")
