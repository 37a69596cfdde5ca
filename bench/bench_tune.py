"""The tuner's figures (issue 24): one PID tune's wall time, and robustness on the perturbed truths of bench_sysid.

(a) ``tune --controller pid`` on belt_cpx.yaml (the default +-20 % uncertainty set), wall time < 5 min. The PID's tunes
    of (a) and (b) take the PID recipe (``pid_recipe``: pid_lead.yaml's lead and setpoint weight on roll and pitch, D on
    the rates; ``--tune-args`` replaces it, ``--tune-args ''`` = tune's defaults).
(b) For each truth of bench/bench_sysid.py (every sysid candidate x U(0.7, 1.3), seeds 0-4): its bags and
    sysid twin (bench_sysid.fit_twin, cached in --out), ``tune --sysid TWIN --controller pid``, then the
    tuned gains on the TRUE model: the full fig. 4.13 profile, nonlinear, estimator in the loop (board
    noise and vibration), judged by the spec's step criteria, and the margins on the true model's
    linearisation. Count the truths where every criterion is met (target >= 4 of 5); the same count for
    today's hand-tuned gains (heli_controller config/pid_tuned.yaml).
(c) The same for the LQR's weights (``--controller lqr``) against its default weights, with the LQR recipe (``lqr_recipe``:
    the delay-aware design, the prefiltered reference and its rate fed forward, margins weighted 20; ``--lqr-tune-args``
    replaces it).
(d) The main job with (a)'s gains file on the real graph: ``launch_rig --params-file DIR/gains.yaml --spec
    spec_default.yaml --check`` in lockstep and with ``--realtime`` (``--lockstep-only``: lockstep alone); PASS when the review's
    checks, the spec's per-axis step checks included, all pass (launch_rig exit 0).

(e) ``--reach``: how far the default spec's margins are reachable at all for a controller type on the nominal
    linearisation, step criteria ignored: per axis, Nelder-Mead over that axis' knobs (3 starts) maximising
    min(PM - 45 deg, 7.5 deg/dB x (GM - 6 dB)) among closed loops that settle; prints the best GM / PM.

    python bench/bench_tune.py [--truths 5] [--skip-time] [--skip-main] [--lockstep-only] [--controllers pid lqr] [--out /tmp/bench_tune]
                               [--reuse-tuned] [--board-seeds 1]
                               [--tune-args '--experiments fig_4_13'] [--lqr-tune-args '--filter --starts 32']
    python bench/bench_tune.py --reach [--controllers pid] [--params FILE ...]
    (--params: the starting params files instead of pid.yaml + pid_tuned.yaml, e.g. one with
    ``<axis>.derivative_on: rate``: the settings they fix are kept, only the knobs move; an axis whose
    ``<axis>.lead_time_constant`` is > 0 there has its lead and setpoint weight searched too)

PASS/FAIL lines; exit 1 on a miss. Times are on a shared machine: ``uptime`` is printed beside them.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_sysid import fit_twin  # noqa: E402

from heli_bringup import closed_loop as CL  # noqa: E402
from heli_bringup import perf_spec as PS  # noqa: E402
from heli_bringup import tuning as T  # noqa: E402
from heli_bringup.tune import main as tune_main  # noqa: E402
from heli_controller.config import default_params_file, load_params, tuned_params  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TIME_LIMIT_S = 300.0


def pid_recipe() -> list[str]:
    """The PID's tune options of (a), (b), (d) unless --tune-args is given (session 11, heli_bringup README issue-24 PID
    paragraph): start from pid_lead.yaml (D on the rates, a lead and P's setpoint weight on roll and pitch), tune the lead
    too, aim the margins at 8 dB / 55 deg with weight 5, the board's noise in the linear pass, 60 evaluations."""
    return ["--params", str(default_params_file()), str(default_params_file("pid_lead.yaml")), "--lead",
            "--margin-aim", "8", "55", "--linear-noise", "--margin-weight", "5", "--evals", "60"]


def lqr_recipe() -> list[str]:
    """The LQR's tune options of (c) unless --lqr-tune-args (or --tune-args) is given (session 12, heli_bringup README
    issue-24 LQR paragraph): K designed for the one-sample delay, the prefiltered reference (0.4 s) and its rate as the
    rates' reference, the margins' shortfall weighted 20 on every model of the set after round 1, the rate filter a
    knob, 32 multi-start points per axis, the board's noise in the linear pass, a 900 s budget (this 2-core machine under
    load: the tunes took 311-587 s, none cut)."""
    return ["--design-delay", "--rate-feedforward", "--margin-weight", "20", "--filter", "--starts", "32", "--linear-noise",
            "--margins-every-model", "--budget", "900"]


MIN_TRUTHS = 4  # of 5


def uptime() -> str:
    return os.popen("uptime").read().strip()


COULOMB_A_DEG = 0.5  # deg: the describing function's amplitude for the Coulomb-equivalent margins (README "Tuner")


def on_truth(values: dict, truth, spec: PS.PerfSpec, seed: int = 0) -> list[PS.Miss]:
    """Misses of ``values`` on the true model: full fig. 4.13, nonlinear, estimator in the loop; margins on its linearisation."""
    run = CL.simulate(values, model_params=truth, sensors=CL.Sensors(seed=seed))
    misses = T.score(run, spec).misses
    return misses + PS.evaluate_margins(T.margins(values, T.linear_loop(truth), 0.0), spec)


def margin_figures(values: dict, truth) -> tuple[str, bool]:
    """The margins on the true model's linearisation (the spec's: Coulomb off) and, beside them, with the Coulomb
    friction's describing function at COULOMB_A_DEG and each loop's crossover (not judged): (text, the second met)."""
    mg = T.margins(values, T.linear_loop(truth), 0.0)
    mc, wc = T.margins_coulomb(values, truth, math.radians(COULOMB_A_DEG))

    def f(m):
        return " ".join(f"{a} {g:.1f}/{p:.1f}" for a, (g, p) in m.items())

    spec = PS.load_default_spec()
    ok = not PS.evaluate_margins(mc, spec)
    return (f"margins GM dB/PM deg {f(mg)} (Coulomb off, judged); with Coulomb's describing function at "
            f"{COULOMB_A_DEG:g} deg and the crossovers {'/'.join(f'{w:.1f}' for w in wc)} rad/s: {f(mc)} "
            f"({'would meet' if ok else 'would miss'} 6 dB / 45 deg; not judged)"), ok


def miss_text(m: PS.Miss) -> str:
    """One miss with how far past its limit (perf_spec.Miss.excess), e.g. 'pitch step at 40.0 s: |e_ss| 0.390 deg > 0.3 deg (+0.090)'."""
    return f"{m}" + ("" if not math.isfinite(m.excess) else f" (by {m.excess:.3g})")


def diagnosis(misses: list[PS.Miss]) -> str:
    """The misses grouped by kind: step criteria per criterion (count, the largest excess), then the margins."""
    kinds = {}
    for m in misses:
        key = ("margins " if m.criterion in PS.MARGIN_KEYS else "steps ") + m.criterion
        kinds.setdefault(key, []).append(m)
    parts = []
    for key, ms in sorted(kinds.items(), key=lambda kv: (kv[0].startswith("margins"), kv[0])):
        worst = max(ms, key=lambda m: m.excess)
        axes = "/".join(dict.fromkeys(m.axis for m in ms))
        parts.append(f"{key.split()[1]} x{len(ms)} ({axes}; worst by {worst.excess:.3g})")
    return "; ".join(parts) or "none"


def main_job(gains: Path, out: Path, realtime: bool) -> tuple[bool, list[str], float]:
    """launch_rig with the gains file and the default spec, --check: (passed, the review's FAIL lines, wall s)."""
    cmd = [str(ROOT / "scripts" / "heli-run"), "heli_bringup", "launch_rig", "--params-file", str(gains),
           "--spec", str(PS.default_spec_path()), "--check", "--out", str(out), *(["--realtime"] if realtime else [])]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t0
    log = p.stdout + p.stderr
    (out.parent / f"{out.name}.log").write_text(log)
    fails = [x.strip() for x in log.splitlines() if "[review] FAIL" in x or "FAILED" in x or " error: " in x]
    return p.returncode == 0, fails, wall


def reach(ctype: str, spec: PS.PerfSpec, params: list[str] | None = None) -> bool:
    """(e): the best margins per axis of ``ctype`` on the nominal linearisation (step criteria ignored)."""
    import math

    import numpy as np
    from scipy.optimize import minimize

    from heli_controller.profiles import StepProfile
    from heli_model_sim.model_params import load_model_params
    from heli_msgs_py.channels import AXES

    lin = T.linear_loop(load_model_params())
    v0 = {**(load_params(*params) if params else tuned_params()), "controller.type": ctype}
    ok = True
    names = None
    if ctype == "pid":  # an axis with its lead on (a --params file sets <axis>.lead_time_constant > 0): its lead is searched too
        lead_axes = [a for a in AXES if float(v0.get(f"{a}.lead_time_constant", 0.0)) > 0]
        names = [*T.PRESETS["pid"], *T.lead_knobs(v0, lead_axes)]
    for j, axis in enumerate(AXES):
        ks = [k for k in T.knobs(ctype, v0, names) if k.axis == axis]
        prof = StepProfile(((0.5, *[1e-3 if i == j else 0.0 for i in range(3)]),), 40.0)

        def f(x, ks=ks, prof=prof, j=j, axis=axis):
            v = T.with_gains(v0, ks, x)
            try:
                tail = T.simulate_linear(v, lin, prof, 0).rpy[-250:, j]
            except ValueError:
                return 1e3
            if not (np.all(np.isfinite(tail)) and np.max(np.abs(tail - 1e-3)) < 1e-4):
                return 1e3  # no settled closed loop: its crossings mean nothing
            gm, pm = T.margins(v, lin, 0.0)[axis]
            return -min(pm - spec.phase_margin_deg, 7.5 * (gm - spec.gain_margin_db))

        best = None
        for scale in (1.0, 0.2, 5.0):
            x0 = T.log_gains(v0, ks) + math.log(scale)
            r = minimize(f, x0, method="Nelder-Mead", options={"maxfev": 200, "initial_simplex": T._simplex(x0, 0.7)})
            if best is None or r.fun < best.fun:
                best = r
        v = T.with_gains(v0, ks, best.x)
        gm, pm = T.margins(v, lin, 0.0)[axis] if best.fun < 1e3 else (math.nan, math.nan)
        good = gm >= spec.gain_margin_db and pm >= spec.phase_margin_deg
        ok &= good
        gains = ", ".join(f"{k.label} {k.get(v):.4g}" for k in ks)
        print(f"{'PASS' if good else 'FAIL'} (e) {ctype} {axis}: best margins GM {gm:.1f} dB, PM {pm:.1f} deg "
              f"(spec {spec.gain_margin_db:g} dB, {spec.phase_margin_deg:g} deg) at {gains}; {uptime()}", flush=True)
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--truths", type=int, default=5, help="truth seeds 0 .. N-1 of bench_sysid (default 5)")
    ap.add_argument("--controllers", nargs="+", default=["pid", "lqr"])
    ap.add_argument("--skip-time", action="store_true", help="skip (a); (d) then needs --out to hold nominal_pid/gains.yaml (else FAIL)")
    ap.add_argument("--skip-main", action="store_true", help="skip (d)")
    ap.add_argument("--lockstep-only", action="store_true", help="(d) in lockstep only (issue 24 wants lockstep and real time: "
                    "the default runs both; a 60 s real-time run)")
    ap.add_argument("--reach", action="store_true", help="only (e): the best margins reachable per axis")
    ap.add_argument("--out", default="/tmp/bench_tune", help="bags, twins and tuned gains go here (cached across runs)")
    ap.add_argument("--reuse-tuned", action="store_true",
                    help="(b)/(c): keep a truth's tuned gains already in --out (tuned_<type>/gains.yaml) instead of tuning again")
    ap.add_argument("--board-seeds", type=int, default=1,
                    help="(b)/(c): also judge the steps with board noise seeds 1 .. N-1 (printed, not counted; default 1: seed 0 only)")
    ap.add_argument("--vibration", action="store_true", help="sysid bags recorded with rotor vibration on the board")
    ap.add_argument("--tune-args", default=None, metavar="'ARGS'",
                    help="tune options for every tune of (a)-(c), one string (e.g. '--experiments fig_4_13'); default: the "
                         "PID's recipe (pid_recipe: pid_lead.yaml, --lead, --margin-aim 8 55, --linear-noise, --margin-weight 5, "
                         "--evals 60) for (a), (b), and the LQR's (lqr_recipe) for (c); '' = tune's defaults everywhere")
    ap.add_argument("--lqr-tune-args", default=None, metavar="'ARGS'",
                    help="(c): the lqr's tune options instead of its recipe (lqr_recipe) or --tune-args (e.g. '--filter "
                         "--starts 32 --linear-noise'; '' = tune's defaults)")
    ap.add_argument("--params", nargs="+", default=None, metavar="FILE",
                    help="with --reach: starting params files (default heli_controller pid.yaml + pid_tuned.yaml)")
    a = ap.parse_args()
    root = Path(a.out)
    root.mkdir(parents=True, exist_ok=True)
    spec = PS.load_default_spec()
    extra = pid_recipe() if a.tune_args is None else a.tune_args.split()
    lqr_extra = a.lqr_tune_args.split() if a.lqr_tune_args is not None else (lqr_recipe() if a.tune_args is None else extra)
    if a.reach:
        return 0 if all([reach(c, spec, a.params) for c in a.controllers]) else 1
    ok = True
    if not a.skip_time:
        print(f"(a) one PID tune on belt_cpx.yaml; {uptime()}", flush=True)
        t0 = time.perf_counter()
        rc = tune_main(["--controller", "pid", "--out", str(root / "nominal_pid"), "--no-progress", *extra])
        wall = time.perf_counter() - t0
        # a finished tune: exit 0 (spec met) or 1 (best gains written, spec missed); 2 = refused input, no tune
        good = wall < TIME_LIMIT_S and rc in (0, 1) and (root / "nominal_pid" / "gains.yaml").is_file()
        ok &= good
        print(f"{'PASS' if good else 'FAIL'} (a) PID tune wall {wall:.1f} s < {TIME_LIMIT_S:.0f} s (tune exit {rc}); {uptime()}",
              flush=True)
    gains = root / "nominal_pid" / "gains.yaml"
    if not a.skip_main and not gains.is_file():
        ok = False
        print(f"FAIL (d) main job: no tuned gains file {gains} (run without --skip-time first)", flush=True)
    elif not a.skip_main:
        for rt in (False,) if a.lockstep_only else (False, True):
            mode = "real time" if rt else "lockstep"
            good, fails, wall = main_job(gains, root / f"main_job_{'rt' if rt else 'lockstep'}", rt)
            ok &= good
            print(f"{'PASS' if good else 'FAIL'} (d) main job ({mode}, launch_rig --params-file {gains} --spec spec_default.yaml "
                  f"--check): {wall:.0f} s wall; {uptime()}", flush=True)
            for x in fails:
                print(f"  {x}", flush=True)
    for ctype in a.controllers:
        before = {**tuned_params(), "controller.type": ctype}
        met, met0, rows = 0, 0, []
        steps_met, steps_met0 = 0, 0  # the step criteria alone (margins left out): what the review of a run can judge
        steps_coulomb = 0  # tuned: the steps met and the margins met with the Coulomb-equivalent damping (not judged)
        for seed in range(a.truths):
            tw = fit_twin(seed, root / "sysid", vibration=a.vibration, reuse=True)
            truth, twin, wall_id = tw.truth, tw.twin_dir, tw.wall_s
            out = tw.dir / f"tuned_{ctype}"
            t0 = time.perf_counter()
            if a.reuse_tuned and (out / "gains.yaml").is_file():
                rc, wall = "cached", math.nan
            else:
                args = lqr_extra if ctype == "lqr" else extra
                rc = tune_main(["--controller", ctype, "--sysid", str(twin), "--out", str(out), "--no-progress", *args])
                wall = time.perf_counter() - t0
            after = load_params(default_params_file(), default_params_file("pid_tuned.yaml"), out / "gains.yaml")
            m1, m0 = on_truth(after, truth, spec), on_truth(before, truth, spec)
            met += not m1
            met0 += not m0
            steps_met += not [x for x in m1 if x.criterion not in PS.MARGIN_KEYS]
            steps_met0 += not [x for x in m0 if x.criterion not in PS.MARGIN_KEYS]
            rows.append((seed, rc, wall, wall_id, m1, m0))
            print(f"truth {seed} {ctype}: sysid {wall_id:.0f} s (nan: cached), tune {wall:.0f} s (exit {rc}); on the true model: tuned "
                  f"{len(m1)} misses, today's {len(m0)} misses; {uptime()}", flush=True)
            for label, ms, v in (("tuned", m1, after), ("today's", m0, before)):
                print(f"  truth {seed} {ctype} {label}: {diagnosis(ms)}", flush=True)
                for x in ms:
                    print(f"    {miss_text(x)}", flush=True)
                text, ok_c = margin_figures(v, truth)
                print(f"    {text}", flush=True)
                if label == "tuned":
                    steps_coulomb += ok_c and not [x for x in ms if x.criterion not in PS.MARGIN_KEYS]
                for bs in range(1, a.board_seeds):  # the same gains and truth, other board noise sequences: the steps only
                    mb = [x for x in on_truth(v, truth, spec, seed=bs) if x.criterion not in PS.MARGIN_KEYS]
                    print(f"    board seed {bs}: steps {'met' if not mb else 'missed: ' + '; '.join(miss_text(x) for x in mb)}", flush=True)
        n = a.truths
        need = MIN_TRUTHS if n == 5 else max(1, math.ceil(0.8 * n))  # at least 4 of 5, never a looser share
        good = met >= need
        ok &= good
        label = "(b)" if ctype == "pid" else "(c)"
        print(f"{'PASS' if good else 'FAIL'} {label} {ctype}: gains tuned on the twin meet the spec on the true model for "
              f"{met} of {n} truths (need {need}); today's {'hand-tuned gains' if ctype == 'pid' else 'default weights'}: "
              f"{met0} of {n}", flush=True)
        print(f"     {ctype}: the step criteria alone (margins left out) met on the true model: tuned {steps_met} of {n}, "
              f"today's {steps_met0} of {n}", flush=True)
        print(f"     {ctype}: (not judged) tuned steps met and the margins met with the Coulomb-equivalent damping "
              f"({COULOMB_A_DEG:g} deg at each loop's crossover): {steps_coulomb} of {n}", flush=True)
        for seed, rc, wall, wall_id, m1, m0 in rows:
            crit = sorted({f"{x.axis} {x.criterion}" for x in m1})
            print(f"  truth {seed}: sysid {wall_id:.0f} s, tune {wall:.0f} s (exit {rc}); tuned misses {len(m1)} {crit}; today's {len(m0)}")
    print(f"uptime: {uptime()}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
