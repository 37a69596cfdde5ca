"""report.md of a fit: parameter table (95 % intervals), correlations, identifiability, plots."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from heli_model_sim.model_params import ModelParams
from heli_msgs_py.channels import AXES
from heli_msgs_py.quaternion import to_euler_zyx
from heli_sysid import parameters as P
from heli_sysid.bags import MIN_COVERAGE
from heli_sysid.fit import FitResult
from heli_sysid.predict import OFFSET_MAX, REINIT_S, corrected_attitude, replay, rms_deg
from heli_sysid.recording import Recording

IDENTIFIED_REL_CI = 0.10  # "identified": fitted and the 95 % interval within +-10 % of the value


def status(res: FitResult, key: str) -> str:
    """identified / fitted relative to held parameters / fitted (weak) / held at prior, with the reason.

    The 95 % interval of a fitted parameter includes the uncertainty of the held ones (their prior,
    +-``res.prior_sd`` 1 sigma relative, propagated through the Jacobian): "identified" means that
    whole interval is below 10 % of the value."""
    if key in res.held:
        return f"held at prior ({res.held[key]})"
    v = abs(res.value[key]) or np.inf
    rel, rel_data = res.ci95[key] / v, res.ci95_data[key] / v
    if rel < IDENTIFIED_REL_CI:
        return "identified"
    movers = [h for h, al in res.aliases.items() if any(a == key for a, _ in al)]
    if rel_data < IDENTIFIED_REL_CI and movers:
        return (f"fitted relative to held {', '.join(movers)} (+-{100 * rel_data:.0f} % from the data, "
                f"+-{100 * rel:.0f} % with the held priors; not identified alone)")
    return f"fitted, weak (+-{100 * rel:.0f} %)"


def identified(res: FitResult) -> list[str]:
    """The parameters reported identifiable."""
    return [k for k in res.fitted if status(res, k) == "identified"]


def _plots(out: Path, rec: Recording, twin: ModelParams, prior: ModelParams) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    idx, qp, wp, start, off = replay(rec, twin)
    _, q0, _, _, _ = replay(rec, prior)
    tt = rec.t[idx]
    ref = rec.truth_q[idx] if rec.truth_q is not None else corrected_attitude(rec, idx, start, off)
    meas = np.degrees(to_euler_zyx(ref, check=False))
    pred = np.degrees(to_euler_zyx(qp, check=False))
    pri = np.degrees(to_euler_zyx(q0, check=False))
    cuts = np.r_[np.nonzero(start)[0], len(idx)]
    figs = []
    fig, ax = plt.subplots(3, 2, figsize=(13, 9), sharex=True)
    for i, a in enumerate(AXES):
        for j in range(len(cuts) - 1):
            sl = slice(cuts[j], cuts[j + 1])
            ax[i, 0].plot(tt[sl], meas[sl, i], "k", lw=0.8, label="measured" if j == 0 else None)
            ax[i, 0].plot(tt[sl], pred[sl, i], "C0", lw=0.8, label="twin" if j == 0 else None)
            ax[i, 0].plot(tt[sl], pri[sl, i], "C3", lw=0.5, alpha=0.6, label="prior" if j == 0 else None)
            ax[i, 1].plot(tt[sl], np.degrees(rec.gyro[idx[sl], i]), "k", lw=0.8, label="gyro" if j == 0 else None)
            ax[i, 1].plot(tt[sl], np.degrees(wp[sl, i]), "C0", lw=0.8, label="twin" if j == 0 else None)
        ax[i, 0].set_ylabel(f"{a} (deg)")
        ax[i, 1].set_ylabel(f"{a} rate (deg/s)")
    ax[0, 0].legend(loc="upper right", fontsize=8)
    ax[0, 1].legend(loc="upper right", fontsize=8)
    ax[2, 0].set_xlabel("t (s)")
    ax[2, 1].set_xlabel("t (s)")
    fig.suptitle(f"{rec.source}: measured vs predicted (recorded commands + fixed output injection, "
                 f"re-initialised every {REINIT_S:.0f} s)")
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


PREDICTION_DEFINITION = (f"Prediction RMS: the bag's recorded commands drive the model from the measured state (attitude: "
                         "the gimbal joint sensors' when the bag has joint_states, else the estimator's; "
                         "gyro, flapping from the 1.5 s of commands and rates before), re-initialised only every "
                         f"{REINIT_S:.0f} s; a fixed output injection, the same for every model (heli_sysid.predict.INJECTION: "
                         "roll/pitch PD on measured - predicted, far weaker than the rig's PIDs; none in yaw), keeps the unstable "
                         "roll/pitch modes bounded. The measured attitude carries a slowly varying bias (the estimator under "
                         "rotor vibration: 0.3-1.3 deg), so each 10 s window has a nuisance roll/pitch offset of the "
                         "measurement, estimated for each model by least squares on that window's replay (2 parameters, "
                         f"|offset| <= {np.degrees(OFFSET_MAX):.1f} deg) and removed from the measurement before the start "
                         "state, the injection and the score. RMS per Euler angle over the run vs ground truth when recorded, "
                         "else the offset-corrected estimator attitude.")


def write_report(out: Path, res: FitResult, base: ModelParams, recs: Sequence[Recording], bags: Sequence[str], model_file: str,
                 wall_s: float, held_out: Sequence[tuple[str, Recording]] = ()) -> None:
    """DIR/report.md + PNGs; ``held_out``: (name, run) pairs not fitted, scored first (and plotted)."""
    twin = res.params(base)
    lines = ["# sysid report\n", f"Bags: {', '.join(bags)}. Prior: {model_file}. Wall time {wall_s:.1f} s "
             f"({res.iterations} batched evaluations).\n",
             f"Fit: {len(res.fitted)} parameters fitted, {len(res.held)} held at their prior. Residual RMS: attitude "
             f"{res.rms_att_deg:.3f} deg, rates {res.rms_rate:.4f} rad/s (1 s shooting segments).\n",
             f"Jacobian (segments' states projected out, columns normalised, all candidates): condition number "
             f"{res.cond:.3g}, numerical rank {res.rank} of {len(res.keys)}. Residual lag-1 autocorrelation {res.rho:.2f}; "
             f"segment-cluster sandwich / white-noise variance {res.inflation:.2f} (median; the larger is used).\n",
             "## Data\n",
             *[f"- {'held out ' if k >= len(recs) else ''}{b}: {r.meta.get('data', f'{len(r)} samples')}"
               for k, (b, r) in enumerate([*zip(bags, recs, strict=True), *held_out])],
             f"\nA bag is used only if it holds at least {100 * MIN_COVERAGE:.0f} % of the samples its metadata.yaml lists "
             "(or of its planned duration): heli_sysid README, 'Data used'. TORN: the bag's file is cut (no MCAP footer, or "
             "fewer messages than metadata.yaml lists); the fit used its readable part.\n",
             "## Parameters\n",
             "| parameter | what | unit | prior | fitted | 95 % interval (data) | 95 % interval (with held priors) | status |",
             "|---|---|---|---|---|---|---|---|"]
    for k in res.keys:
        c = P.BY_KEY[k]
        v = abs(res.value[k]) or 1.0
        cid = f"+-{res.ci95_data[k]:.3g} ({100 * res.ci95_data[k] / v:.1f} %)" if k in res.ci95 else "-"
        ci = f"+-{res.ci95[k]:.3g} ({100 * res.ci95[k] / v:.1f} %)" if k in res.ci95 else "-"
        lines.append(f"| {k} | {c.what} | {c.unit} | {res.prior[k]:.5g} | {res.value[k]:.5g} | {cid} | {ci} | {status(res, k)} |")
    for name, why in P.NOT_IN_MODEL.items():
        lines.append(f"| ({name}) | {why} | | | | | | not a model parameter |")
    lines.append(f"\nIdentified = fitted and the 95 % interval *including the held parameters' prior uncertainty* "
                 f"(+-{100 * res.prior_sd * 3 ** 0.5:.0f} % uniform, propagated through the Jacobian) < 10 % of the value. "
                 "Held parameters keep their prior; fitted parameters that move with a held one (alias > 0.1) are fitted "
                 "*relative to it*.\n")
    if res.aliases:
        lines.append("## Held parameters and what moves with them\n")
        for h, al in res.aliases.items():
            lines.append(f"- {h}: {res.held.get(h, '')}; a 1 % change of it moves " +
                         (", ".join(f"{a} by {c:+.2f} %" for a, c in al) or "nothing fitted"))
        lines.append("")
    if res.combos:
        lines.append("## Combinations the data determine (pairs with |r| > 0.95 when every candidate is fitted)\n")
        lines.append("Neither a nor b alone is known well, but a / b^beta is (factor units ~ relative changes).\n")
        lines.append("| determined combination | 95 % interval (relative) | r(a, b) |")
        lines.append("|---|---|---|")
        lines += [f"| {a} / {b}^{beta:.2f} | +-{100 * w:.1f} % | {r:+.3f} |" for a, b, beta, w, r in res.combos[:12]]
        lines.append("")
    if res.corr.size:
        lines.append("## Correlations of the fitted set (|r| > 0.8)\n")
        pairs = [(res.fitted[i], res.fitted[j], res.corr[i, j]) for i in range(len(res.fitted)) for j in range(i + 1, len(res.fitted))
                 if abs(res.corr[i, j]) > 0.8]
        lines += [f"- {a} / {b}: {r:+.3f}" for a, b, r in sorted(pairs, key=lambda t: -abs(t[2]))] or ["- none"]
        lines.append("\nFull matrix: correlations.csv.\n")
        np.savetxt(out / "correlations.csv", res.corr, delimiter=",", header=",".join(res.fitted), fmt="%.4f")
    lines.append("## Prediction\n")
    lines.append(PREDICTION_DEFINITION + " Held-out bags (`sysid --held-out BAG`) are not fitted.\n")
    lines.append("| bag | used | reference | twin roll/pitch/yaw RMS (deg) | prior roll/pitch/yaw RMS (deg) |")
    lines.append("|---|---|---|---|---|")
    rows = [(b, r, "held out") for b, r in held_out] + [(b, r, "fitted") for b, r in zip(bags, recs, strict=True)]
    for b, r, used in rows:
        ref = "ground_truth" if r.truth_q is not None else ("joint_states" if r.estimator_q is not None else "attitude")
        tw, pr = rms_deg(r, twin), rms_deg(r, base)
        lines.append(f"| {b} | {used} | {ref} | {' / '.join(f'{x:.2f}' for x in tw)} | {' / '.join(f'{x:.2f}' for x in pr)} |")
    figs = _plots(out, held_out[0][1] if held_out else recs[0], twin, base)
    lines.append("")
    lines += [f"![{f}]({f})" for f in figs]
    lines.append("\nIntervals assume the model structure is right; they include the sensor/estimator noise as seen in the "
                 "residuals (sandwich over 3 s clusters of segments) and the held parameters' prior.\n")
    (out / "report.md").write_text("\n".join(lines) + "\n")
