"""tune: gains that meet a performance spec, on the model or the sysid twin (issue 24).

    tune [--model-file M.yaml | --sysid DIR] --controller TYPE [--spec spec.yaml] --out DIR
    tune --apply /heli/pid DIR/gains.yaml [--dry-run]

Writes DIR/gains.yaml (``param dump``'s form: ``/heli/pid:`` / ``ros__parameters``; loaded by
``--ros-args --params-file``, ``param load``, ``launch_rig --params-file``) and DIR/report.md (the
thesis 2.7 criteria before and after beside the spec, margins, effort, servo travel, step plots).
The search and its evaluations: heli_bringup.tuning. Exit 0: the spec is met on every model of the
uncertainty set; 1: the best gains found are written and the criteria still missed are printed;
2: unusable input (a model file of another schema, a sysid folder without model.yaml or
intervals.yaml, a bad spec, an unknown controller type), found before anything runs, nothing written.
``--apply`` sends a gains file to a running node (heli_bringup.gains_apply; ``--dry-run`` prints
the differences only).
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from heli_bringup import param_io
from heli_bringup import perf_spec as PS
from heli_bringup import tuning as T
from heli_msgs_py import cli
from heli_msgs_py.channels import AXES
from heli_msgs_py.topics import CONTROLLER_NODE, NAMESPACE

NODE_FQN = f"{NAMESPACE}/{CONTROLLER_NODE}"  # /heli/pid


def parse(argv: list[str] | None) -> Any:
    from heli_controller.controller import types

    ap = cli.ArgumentParser(prog="tune", description=__doc__.splitlines()[0])
    ap.add_argument("--model-file", default="", help="model YAML (belt_cpx.yaml schema; default: belt_cpx.yaml)")
    ap.add_argument("--sysid", default="", help="sysid output folder: its model.yaml, sampled within intervals.yaml's 95 %% intervals")
    ap.add_argument("--controller", default="", help=f"controller.type to tune ({', '.join(types())})")
    ap.add_argument("--spec", default="", help="performance spec YAML (default: heli_bringup config/spec_default.yaml)")
    ap.add_argument("--out", default="", help="output folder (gains.yaml, report.md, steps.png)")
    ap.add_argument("--params", nargs="*", default=None, metavar="FILE",
                    help="starting params files (default: heli_controller pid.yaml + pid_tuned.yaml, today's gains)")
    ap.add_argument("--gains", default="", help="comma list of parameters to tune (default: the type's preset, heli_bringup.tuning)")
    ap.add_argument("--derivative-on", choices=("rate", "keep"), default="rate",
                    help="pid: rate (default) = the D term on the measured body rates for every axis (heli_controller "
                         "config/pid_rate.yaml after the starting params; gains.yaml then carries derivative_on: rate): the "
                         "mode whose roll margins are reachable (bench_tune --reach); keep = the starting params' mode")
    ap.add_argument("--filter", action="store_true",
                    help="pid: tune each judged axis' D filter time constant (derivative_filter_time_constant) too; "
                         "lqr: the rate filter's (lqr.rate_filter_time_constant, one for every axis, with roll's knobs)")
    ap.add_argument("--prefilter", action="store_true",
                    help="lqr: tune the reference prefilter's time constant (lqr.reference_filter_time_constant, one for every "
                         "axis, with roll's knobs; default 0 = off) too")
    ap.add_argument("--design-delay", action="store_true",
                    help="lqr: design K with the one-sample command delay as a design state (lqr.design_delay_samples 1, "
                         "heli_controller README; gains.yaml then carries it): higher phase margins for the same weights")
    ap.add_argument("--rate-feedforward", action="store_true",
                    help="lqr: the prefiltered reference's rate is the rate states' reference (lqr.reference_rate_feedforward "
                         f"true; the prefilter starts at {T.RATE_FEEDFORWARD_PREFILTER_S:g} s where the params have it off; "
                         "gains.yaml then carries both): the loop follows the filtered reference instead of braking against it")
    ap.add_argument("--lead", nargs="*", default=None, metavar="AXIS",
                    help="pid: tune a lead (T s + 1) / (a T s + 1) on the output of these axes (default roll pitch: behind the "
                         "flybar's lag) and P's setpoint weight b: <axis>.lead_time_constant (starting at "
                         f"{T.LEAD_START_S:g} s where the params have none), .lead_ratio, .setpoint_weight (heli_controller "
                         "README 'PID'); default off (no lead)")
    ap.add_argument("--starts", type=int, default=0,
                    help="multi-start: per axis, the linear cost on N quasi-random points of its knobs within +-"
                         "--start-decades of the starting gains; the search starts from the best (default 0: off)")
    ap.add_argument("--linear-noise", action="store_true",
                    help="the linear pass feeds the controller the board's rate noise and rotor vibration (as the nonlinear "
                         "check): gains the noise drives into the actuator limits pay for it there")
    ap.add_argument("--margins-every-model", action="store_true",
                    help="the margins' cost on the worst model of the set in the linear rounds after the first (default: the "
                         "nominal model's; the verdict judges every model's margins)")
    ap.add_argument("--start-decades", type=float, default=1.0, help="the multi-start box, decades either side (default 1)")
    ap.add_argument("--headroom", type=float, default=0.8,
                    help="the search aims at the spec's overshoot, settling and e_ss limits x this (default 0.8; the verdict "
                         "uses the spec): room for what the final check and the real graph add")
    ap.add_argument("--margin-weight", type=float, default=1.0,
                    help="weight of the loop margins' shortfall in the cost against the step criteria (default 1)")
    ap.add_argument("--margin-aim", type=float, nargs=2, default=None, metavar=("DB", "DEG"),
                    help="the margins' cost aims at these gain / phase margins instead of the spec's (>= them; the verdict "
                         "uses the spec): room for a true plant outside the model set")
    ap.add_argument("--models", type=int, default=3, help="models in the uncertainty set, the nominal one included (default 3)")
    ap.add_argument("--uncertainty", type=float, default=0.2, help="without --sysid: +- this fraction on inertia, friction, flapping")
    ap.add_argument("--delay", type=float, default=0.0,
                    help="s from a sample to the action of its command beyond the lockstep graph's (0: the graph's timing; "
                         "0.02: one sample, as on hardware with a slow host)")
    ap.add_argument("--seed", type=int, default=0, help="board noise and model draws")
    ap.add_argument("--experiments", choices=("axis", "fig_4_13"), default="fig_4_13",
                    help="fig_4_13 (default): every axis scored on the whole profile, the windows the review judges (a step's "
                         "ends at the next change of any axis); axis: one axis' steps at a time, 10 s each (faster per evaluation)")
    ap.add_argument("--evals", type=int, default=100, help="linear-pass evaluations per axis")
    ap.add_argument("--nonlinear-evals", type=int, default=12,
                    help="Nelder-Mead evaluations per axis of the nonlinear refinement where the nonlinear check misses (default 12)")
    ap.add_argument("--budget", type=float, default=240.0, help="wall s after which the nonlinear refinement stops")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--apply", nargs=2, metavar=("NODE", "FILE"), help="send FILE's parameters to the running NODE and exit")
    ap.add_argument("--dry-run", action="store_true", help="with --apply: print the differences, change nothing")
    return ap.parse_args(argv)


def read_inputs(a: Any) -> tuple[Any, list[Any], PS.PerfSpec, dict[str, Any], list[T.Knob], str]:
    """Every input checked before anything runs (cli.InputError -> exit 2): -> (nominal model,
    uncertainty set, spec, starting values, knobs, model description)."""
    from heli_controller.config import default_params_file, load_params
    from heli_controller.controller import make_controller, types
    from heli_model_sim.model_params import default_model_file, load_model_params

    if not a.controller:
        raise cli.InputError("--controller is required (tune) unless --apply")
    if not a.out:
        raise cli.InputError("--out is required")
    if a.controller not in types():
        raise cli.InputError(f"--controller: unknown controller type {a.controller!r} (registered: {', '.join(types())})")
    if a.model_file and a.sysid:
        raise cli.InputError("--model-file and --sysid exclude each other (the sysid folder holds its model.yaml)")
    if not 1 <= a.models <= 50:
        raise cli.InputError(f"--models must be in [1, 50], got {a.models}")
    if not 0.0 <= a.uncertainty < 1.0:
        raise cli.InputError(f"--uncertainty must be in [0, 1), got {a.uncertainty}")
    if not 0.0 <= a.delay <= 0.2:
        raise cli.InputError(f"--delay must be in [0, 0.2] s, got {a.delay}")
    if not (math.isfinite(a.margin_weight) and a.margin_weight >= 0.0):
        raise cli.InputError(f"--margin-weight must be a finite number >= 0, got {a.margin_weight}")
    if a.margin_aim is not None and not all(math.isfinite(x) and 0.0 <= x < 180.0 for x in a.margin_aim):
        raise cli.InputError(f"--margin-aim: two finite numbers (dB, deg) in [0, 180), got {a.margin_aim}")
    if not 0.0 < a.headroom <= 1.0:
        raise cli.InputError(f"--headroom must be in (0, 1], got {a.headroom}")
    if a.filter and a.controller not in ("pid", "lqr"):
        raise cli.InputError("--filter: only the pid (D filter) and the lqr (rate filter) have a filter knob")
    if a.prefilter and a.controller != "lqr":
        raise cli.InputError("--prefilter: only the lqr has a reference prefilter (lqr.reference_filter_time_constant)")
    if a.design_delay and a.controller != "lqr":
        raise cli.InputError("--design-delay: only the lqr has a design delay (lqr.design_delay_samples)")
    if a.rate_feedforward and a.controller != "lqr":
        raise cli.InputError("--rate-feedforward: only the lqr has a reference rate feedforward (lqr.reference_rate_feedforward)")
    if a.lead is not None:
        if a.controller != "pid":
            raise cli.InputError("--lead: only the pid has a lead (<axis>.lead_time_constant)")
        bad = [x for x in a.lead if x not in AXES]
        if bad:
            raise cli.InputError(f"--lead: unknown axis {bad[0]!r} (one of {', '.join(AXES)})")
    if not 0 <= a.nonlinear_evals <= 1000:
        raise cli.InputError(f"--nonlinear-evals must be in [0, 1000], got {a.nonlinear_evals}")
    if not 0 <= a.starts <= 1024:
        raise cli.InputError(f"--starts must be in [0, 1024], got {a.starts}")
    if not (math.isfinite(a.start_decades) and 0.0 < a.start_decades <= 6.0):
        raise cli.InputError(f"--start-decades must be in (0, 6], got {a.start_decades}")
    with cli.inputs("--spec"):
        spec = PS.load_spec(a.spec) if a.spec else PS.load_default_spec()
    if a.sysid:
        d = Path(a.sysid)
        if not (d / "model.yaml").is_file():
            raise cli.InputError(f"--sysid: {d} holds no model.yaml (not a sysid output folder)")
        if not (d / "intervals.yaml").is_file():
            raise cli.InputError(f"--sysid: {d} holds no intervals.yaml (no 95 % intervals: re-run sysid of this version)")
        with cli.inputs("--sysid"):
            base = load_model_params(d / "model.yaml")
            iv = T.read_intervals(d / "intervals.yaml")
        models = T.sysid_models(base, iv, a.models, a.seed)
        what = f"sysid twin {d / 'model.yaml'} ({len(iv)} fitted parameters sampled within their 95 % intervals)"
    else:
        path = a.model_file or str(default_model_file())
        with cli.inputs("--model-file"):
            base = load_model_params(path)
        models = T.uncertainty(base, a.models, a.uncertainty, a.seed)
        what = f"{path} (+-{100 * a.uncertainty:.0f} % on inertia, friction and flapping)"
    with cli.inputs("--params"):
        files = a.params if a.params is not None else [default_params_file(), default_params_file("pid_tuned.yaml")]
        values = load_params(*files)
    if a.controller == "pid" and a.derivative_on == "rate":
        values.update({f"{x}.derivative_on": "rate" for x in AXES})  # as config/pid_rate.yaml
    values["controller.type"] = a.controller
    if a.design_delay:
        values[T.LQR_DESIGN_DELAY] = 1
    if a.rate_feedforward:
        values[T.LQR_RATE_FEEDFORWARD] = True
        if not float(values[T.LQR_PREFILTER]) > 0:
            values[T.LQR_PREFILTER] = T.RATE_FEEDFORWARD_PREFILTER_S
    with cli.inputs("--gains"):
        names = [g.strip() for g in a.gains.split(",") if g.strip()] or None
        if a.filter:
            names = [*(names or T.PRESETS[a.controller]), *T.filter_knobs(values, [x for x in AXES if x in spec.axes])]
        if a.prefilter:
            names = [*(names or T.PRESETS[a.controller]), *T.prefilter_knobs(values)]
        if a.lead is not None:
            lead_axes = [x for x in (a.lead or T.LEAD_AXES) if x in spec.axes]
            for x in lead_axes:
                if not float(values.get(f"{x}.lead_time_constant", 0.0)) > 0:
                    values[f"{x}.lead_time_constant"] = T.LEAD_START_S
            names = [*(names or T.PRESETS[a.controller]), *T.lead_knobs(values, lead_axes)]
        ks = T.knobs(a.controller, values, names)
    with cli.inputs("--params"):
        make_controller({**values, "driver.collective": base.hover_collective})
    return base, models, spec, values, ks, what


def main(argv: list[str] | None = None) -> int:
    """Entry point (console_scripts tune)."""
    a = parse(argv)
    if a.apply:
        def apply() -> int:
            from heli_bringup.gains_apply import apply_gains

            return apply_gains(a.apply[0], a.apply[1], a.dry_run)

        return cli.guard("tune", a.debug, apply)
    return cli.guard("tune", a.debug, lambda: run(a))


def run(a: Any) -> int:
    from tqdm import tqdm

    from heli_bringup import closed_loop as CL

    w0 = time.perf_counter()
    _base, models, spec, values, ks, what = read_inputs(a)
    out = Path(a.out).resolve()
    with cli.inputs("--out"):
        out.parent.mkdir(parents=True, exist_ok=True)
    st = T.Settings(delay_s=a.delay, linear_evals=a.evals, experiments=a.experiments, budget_s=a.budget, sensors=CL.Sensors(seed=a.seed),
                    margin_weight=a.margin_weight, margin_aim=tuple(a.margin_aim) if a.margin_aim else None,
                    headroom=a.headroom, starts=a.starts, start_decades=a.start_decades,
                    linear_noise=a.linear_noise, margins_all_models=a.margins_every_model, nonlinear_evals=a.nonlinear_evals)
    n_axes = sum(1 for x in AXES if x in spec.axes)
    total = n_axes * (a.evals + (st.rounds - 1) * (a.evals // 2)) + 2 * len(models)
    bar = tqdm(total=total, desc="tune", unit="eval", disable=a.no_progress, file=sys.stderr)

    def progress(stage: str, n: int) -> None:
        bar.set_postfix_str(stage, refresh=False)
        bar.update(n)

    print(f"tune: {a.controller} on {what}; {len(models)} models; spec {spec.source}", file=sys.stderr)
    res = T.search(values, ks, models, spec, st, progress)
    bar.close()
    with cli.output_folder(out) as tmp:
        (tmp / "gains.yaml").write_text(gains_text(res, a, what))
        write_report(tmp, res, spec, a, what, time.perf_counter() - w0)
    wall = time.perf_counter() - w0
    gains = ", ".join(f"{k.label} {k.get(res.values):.4g}" for k in ks)
    print(f"tune: {gains}")
    print(f"tune: wrote {out}/gains.yaml and {out}/report.md in {wall:.1f} s "
          f"({res.evals['linear']} linear, {res.evals['nonlinear']} nonlinear evaluations)")
    if res.misses:
        for m in res.misses:
            print(f"tune: spec not met: {m}", file=sys.stderr)
        print(f"tune: failed: {len(res.misses)} criteria of the spec still missed (worst model); best gains written", file=sys.stderr)
        return cli.EXIT_FAILED
    print("tune: every criterion of the spec met on every model")
    return 0


def gains_text(res: T.Result, a: Any, what: str) -> str:
    """gains.yaml: the tuned parameters in param dump's form, with a header saying where they come from."""
    head = (f"# Tuned by `tune --controller {a.controller}` on {what}; spec {a.spec or 'spec_default.yaml'}.\n"
            f"# {'Every criterion met' if res.met else f'{len(res.misses)} criteria still missed'} (report.md). "
            "Load after the controller's own params files.\n")
    return head + param_io.dump(NODE_FQN, T.gain_params(res.values, res.knobs))


def _f(x: float, fmt: str) -> str:
    return "—" if x is None or not math.isfinite(x) else format(x, fmt)


def write_report(out: Path, res: T.Result, spec: PS.PerfSpec, a: Any, what: str, wall_s: float) -> None:
    """report.md + steps.png."""
    lines = [f"# tune report: {a.controller}\n",
             f"Model: {what}; {len(res.final)} models (model 0 = nominal). Spec: {spec.source}. Command delay beyond the "
             f"lockstep graph's: {a.delay * 1e3:.0f} ms. Wall time {wall_s:.1f} s ({res.evals['linear']} linear, "
             f"{res.evals['nonlinear']} nonlinear evaluations; load {' '.join(f'{x:.2f}' for x in os.getloadavg())}).\n",
             "Search (heli_bringup.tuning): Nelder-Mead on log-gains, axis by axis, on the hover linearisation of every "
             "model (controller objects, zero-order hold, actuator limits) with "
             + ("each axis' fig. 4.13 steps as one experiment (10 s per step, the other axes held)" if a.experiments == "axis"
                else "the whole fig. 4.13 profile, each axis scored on it (the other axes' steps inside its windows)")
             + "; then the same experiments nonlinear (heli_bringup.closed_loop: plant core, simulated "
             "SEN-10724 with noise and rotor vibration, the estimator objects) with a short refinement where they miss; "
             "then the final check below: the full fig. 4.13 profile, nonlinear, estimator in the loop, every model.\n",
             "## Gains\n", "| gain | before | after |", "|---|---|---|"]
    lines += [f"| {k.label} | {k.get(res.before):.4g} | {k.get(res.values):.4g} |" for k in res.knobs]
    lines.append("\n## Verdict\n")
    lines += [f"- NOT MET: {m}" for m in res.misses] or ["- every criterion of the spec met on every model"]
    lines.append("")
    lines += ["## Thesis 2.7 criteria, fig. 4.13 steps, nominal model (on the attitude the controller sees)\n",
              "| axis | t (s) | step (deg) | overshoot % (spec) | settling s (spec) | e_ss deg (spec) | e_ss vs truth deg | "
              "effort RMS / servo travel TV (U) |", "|---|---|---|---|---|---|---|---|"]
    for label, sc in (("before", res.final_before[0]), ("after", res.final[0])):
        for s, et in zip(sc.steps, sc.ess_truth, strict=True):
            ax = spec.axes[s.axis]
            lines.append(f"| {s.axis} ({label}) | {s.t_start:.1f} | {s.ref_before:+.1f} -> {s.ref:+.1f} | "
                         f"{_f(s.overshoot_pct, '.1f')} ({ax.overshoot_pct:g}) | {_f(s.settling_time, '.2f')} ({ax.settling_s:g}) | "
                         f"{s.ess:+.3f} ({ax.ess_deg:g}) | {_f(et, '+.3f')} | {s.effort_rms:.4f} / {s.effort_tv:.3f} |")
    lines.append("\ne_ss vs truth also holds the estimator's bias, which gains cannot remove (not judged). A step's window ends at "
                 "the next reference change of any axis (heli_bringup.perf_spec).\n")
    lines += ["## Coupling, nominal model: a held axis' peak deviation while other axes step (deg)\n",
              "To the next reference change of any axis; judged only where the spec gives `coupling_deg`.\n",
              "| axis (held) | stepped | t (s) | before | after | limit |", "|---|---|---|---|---|---|"]
    before = {(c.axis, round(c.t_start, 2)): c for c in res.final_before[0].coupling}
    for c in res.final[0].coupling:
        b = before.get((c.axis, round(c.t_start, 2)))
        lim = spec.axes[c.axis].coupling_deg
        lines.append(f"| {c.axis} | {c.cause} | {c.t_start:.1f} | {_f(b.peak_dev if b else math.nan, '.2f')} | {c.peak_dev:.2f} | "
                     f"{'—' if lim is None else format(lim, 'g')} |")
    lines.append("")
    lines += ["## Every model (full profile, nonlinear)\n",
              "| model | misses before | misses after | servo travel before / after (U) | GM dB r/p/y after (spec) | PM deg r/p/y after |",
              "|---|---|---|---|---|---|"]
    for i, (b, c, mg) in enumerate(zip(res.final_before, res.final, res.margins, strict=True)):
        gm = " / ".join(_f(mg[x][0], ".1f") for x in AXES)
        pm = " / ".join(_f(mg[x][1], ".1f") for x in AXES)
        lines.append(f"| {i} | {len(b.misses)} | {len(c.misses)} | {b.effort_tv:.2f} / {c.effort_tv:.2f} | "
                     f"{gm} ({spec.gain_margin_db:g}) | {pm} ({spec.phase_margin_deg:g}) |")
    mg0 = res.margins_before[0]
    lines.append(f"\nMargins before (nominal): GM {' / '.join(_f(mg0[x][0], '.1f') for x in AXES)} dB, "
                 f"PM {' / '.join(_f(mg0[x][1], '.1f') for x in AXES)} deg. Each loop broken at its actuator input with the "
                 "other two closed, on the hover linearisation with the command delay; GM = the smaller of the gain increase "
                 "and decrease to instability (the roll and pitch plants are unstable open loop).\n")
    lines += ["## Search log\n", *[f"- {x}" for x in res.log], ""]
    if _plot(out / "steps.png", res):
        lines.append("![step responses before and after](steps.png)\n")
    (out / "report.md").write_text("\n".join(lines) + "\n")


def _plot(path: Path, res: T.Result) -> bool:
    """Per-axis step responses before / after (nominal model, full profile); False when matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, axs = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for i, axis in enumerate(AXES):
        ax = axs[i]
        for key, style in (("before", "C1"), ("after", "C0")):
            r = res.runs[key]
            ax.plot(r.t, np.degrees(r.seen[:, i]), style, lw=1, label=f"{key} (estimate)")
        ax.plot(res.runs["after"].t, np.degrees(res.runs["after"].ref[:, i]), "k--", lw=0.8, label="reference")
        ax.set_ylabel(f"{axis} (deg)")
        ax.grid(True, alpha=0.3)
    axs[0].legend(loc="upper left", fontsize=8)
    axs[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


if __name__ == "__main__":
    raise SystemExit(main())
