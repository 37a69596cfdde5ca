"""review: offline report of a recorded run — `review BAG --out DIR`.

Reads a rosbag2 MCAP bag (closed, or without metadata.yaml after a SIGKILL) and writes
DIR/summary.md, DIR/metrics.json and PNG plots. Four stages, one module each (no rclpy):
- heli_bringup.review_load: the bag decoded into per-topic series (``Run``);
- heli_bringup.review_analysis: the figures (thesis 2.7 step criteria, estimator errors vs
  ground truth, loop latency and missed samples, the bag's integrity) as ``Results``, the keys
  of metrics.json;
- heli_bringup.review_plots: the PNG figures (cf. thesis figs. 4.3-4.5, 4.13-4.16, latency);
- heli_bringup.review_report: the checks, notes, '[review] ...' lines and summary.md.
This module runs them in order (:func:`review`) and is the CLI; it re-exports the stages' names.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from heli_bringup import bagio
from heli_bringup import metrics as M
from heli_bringup.perf_spec import PerfSpec, load_spec
from heli_bringup.review_analysis import (  # noqa: F401  (re-exported: review.X as before the split)
    ERROR_LEVEL,
    HW_START_S,
    STEP_MATCH_S,
    TAIL_SAMPLES,
    WALL_CLOCK_NS,
    Integrity,
    Loop,
    ProfileSteps,
    Results,
    add_offline_gyro_only,
    analyse,
    duration_tolerance,
    integrity,
    planned_duration,
    profile_steps,
    reported_misses,
)
from heli_bringup.review_load import A, Run, Series, estimator_type, load, status_value, truth_rpy  # noqa: F401
from heli_bringup.review_plots import plots, write_output  # noqa: F401
from heli_bringup.review_report import (  # noqa: F401
    _clean,
    checks,
    format_misses,
    notes,
    summary_md,
    unwritten_lines,
    verdict_lines,
)
from heli_msgs_py import cli


def review(bag: str | Path, out_dir: str | Path, ss_window: float = 1.0, band: float = 0.05, rate_hz: float = 50.0,
           skip_s: float = 0.0, max_ess_deg: float = 1.0, max_rms_deg: float = 2.0, progress: bool | None = None,
           gyro_alignment: int = 100, planned_s: float | None = None, compare: dict[str, str | Path] | None = None,
           label: str = "this run", spec: PerfSpec | None = None) -> Results:
    """Load, analyse, plot, write the report folder; return the results dict (``checks``:
    name -> pass, ``reasons``: name -> why it failed). ``planned_s``: the run's planned
    length (default: from the recorder's health record in the bag). ``compare``: label -> other
    bag: their reference steps side by side with this run's (``label``) in the report
    (controllers compared on one profile). ``spec``: its criteria are checks too, one per
    judged axis (heli_bringup.spec_review)."""
    out = Path(out_dir)
    unwritten: dict[str, str] = {}  # output file -> why it could not be written (full disk...)
    try:
        out.mkdir(parents=True, exist_ok=True)
        folder_ok = True
    except OSError as e:
        unwritten[str(out)] = bagio.describe_os_error(e)
        folder_ok = False
    run = load(bag, progress)
    if gyro_alignment > 0:
        add_offline_gyro_only(run, gyro_alignment)
    res = analyse(run, ss_window=ss_window, band=band, rate_hz=rate_hz, skip_s=skip_s, planned_s=planned_s, spec=spec)
    figs = plots(run, out, unwritten) if folder_ok else []
    ok, why = checks(res, max_ess_deg, max_rms_deg, rate_hz)
    res["checks"] = ok
    res["reasons"] = why
    res["failures"] = [f"{k}: {v}" for k, v in why.items()]
    res["notes"] = notes(res)
    res["figures"] = figs
    res["unwritten"] = unwritten  # (filled further if metrics.json / summary.md fail too)
    md = summary_md(res, figs, ok, why)
    if compare:
        runs = {label: _clean(res["steps"])}
        for lab, other in compare.items():
            runs[lab] = _clean(analyse(load(other, progress), ss_window=ss_window, band=band, rate_hz=rate_hz)["steps"])
        res["compare"] = {lab: str(b) for lab, b in compare.items()}
        md += "\n## Reference steps compared (thesis 2.7, heli_bringup.metrics)\n\n" + M.compare_table(runs) + "\n"
    if folder_ok:
        write_output(out / "metrics.json", lambda path: path.write_text(json.dumps(_clean(res), indent=1)), unwritten)
        write_output(out / "summary.md", lambda path: path.write_text(md), unwritten)
    return res



def main(argv: list[str] | None = None) -> int:
    """CLI entry point: 0 reviewed (and, with --check, every check passed), 1 a check failed (--check)
    or the review failed, 2 a bag or option it cannot use (one line, nothing written; heli_msgs_py.cli)."""
    ap = cli.ArgumentParser(prog="review", description=__doc__.split("\n")[0])
    ap.add_argument("bag", help="rosbag2 folder (or .mcap file)")
    ap.add_argument("--out", default=None, help="report folder (default: <bag>_report)")
    ap.add_argument("--ss-window", type=float, default=1.0, help="steady-state averaging window at the end of each step, s")
    ap.add_argument("--band", type=float, default=0.05, help="settling band, fraction of the step")
    ap.add_argument("--rate", type=float, default=50.0, help="nominal sensor rate, Hz (stamp-gap check)")
    ap.add_argument("--skip", type=float, default=0.0, help="ignore the first SKIP s of estimator error")
    ap.add_argument("--max-ess", type=float, default=1.0, help="check: |steady-state error| limit, deg")
    ap.add_argument("--max-rms", type=float, default=2.0, help="check: estimator RMS limit, deg")
    ap.add_argument("--gyro-alignment", type=int, default=100,
                    help="samples the offline gyro-only estimate aligns on when imu/rpy/gyro is not recorded (0: none)")
    ap.add_argument("--duration", type=float, default=0.0,
                    help="planned run length, s (default: the recorder's planned_duration stored in the bag; 0 = unknown)")
    ap.add_argument("--label", default="this run", help="name of this run in the --compare table (e.g. lqr)")
    ap.add_argument("--compare", action="append", default=[], metavar="LABEL=BAG",
                    help="another run's bag whose reference steps go side by side with this run's (repeatable)")
    ap.add_argument("--spec", default="", metavar="FILE",
                    help="performance spec (heli_bringup.perf_spec, e.g. share/heli_bringup/config/spec_default.yaml): "
                         "its criteria are checks too, one per axis, on every reference step")
    ap.add_argument("--check", action="store_true", help="exit 1 if a check fails")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--progress", dest="progress", action="store_true", default=None, help="always show the progress bar")
    g.add_argument("--no-progress", dest="progress", action="store_false", help="never show it")
    a = ap.parse_args(argv)
    return cli.guard("review", a.debug, lambda: _main(a))


def _main(a: argparse.Namespace) -> int:
    out = Path(a.out) if a.out else Path(str(Path(a.bag).resolve()).rstrip("/") + "_report")
    compare = {}
    for c in a.compare:
        lab, sep, path = c.partition("=")
        if not sep:
            raise cli.InputError(f"--compare {c!r}: expected LABEL=BAG")
        compare[lab] = path
    with cli.inputs():  # BagError names the file: refused before any report is written
        for b in [a.bag, *compare.values()]:
            bagio.check_readable(b)
    spec = None
    if a.spec:
        with cli.inputs("--spec"):  # the message names the file and the key
            spec = load_spec(a.spec)
    res = review(a.bag, out, a.ss_window, a.band, a.rate, a.skip, a.max_ess, a.max_rms, a.progress, a.gyro_alignment,
                 a.duration if a.duration > 0 else None, compare or None, a.label, spec)
    for line in verdict_lines(res):
        print(line)
    lost = unwritten_lines(res)
    for line in lost:
        print(line)
    if lost:  # the verdict above is all there is of the report: exit 1 with or without --check
        print(f"[review] report incomplete: {len(lost)} output(s) of {out} not written", file=sys.stderr)
        return 1
    print(f"[review] report: {out / 'summary.md'}")
    return 1 if a.check and not all(res["checks"].values()) else 0


if __name__ == "__main__":
    sys.exit(main())
