"""sysid: fit the plant model to recorded runs -> a twin model YAML and a report.

    sysid --bag B [--bag B2 ...] --model-file BASE.yaml --out DIR [--held-out H ...] [--fit k1,k2 ...]

DIR/model.yaml (belt_cpx.yaml's schema, loadable by plant_node / launch_rig --model-file),
DIR/intervals.yaml (every fitted parameter's value and 95 % half-width: what ``tune --sysid`` samples),
DIR/report.md with plots. Everything is written to a temporary folder beside DIR and renamed
at the end: a bad input (bag, model file, option) writes nothing and exits 2 with one line, before any
fitting; a fitted model that fails the physical checks of heli_model_sim.model_params is not written (exit 1).
No traceback unless ``--debug`` (heli_msgs_py.cli).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from heli_model_sim.model_params import ModelParamsError, load_model_params
from heli_msgs_py import cli
from heli_msgs_py.yaml_file import load_mapping
from heli_sysid import parameters as P
from heli_sysid.bags import load

if TYPE_CHECKING:
    from heli_sysid.fit import FitResult


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = cli.ArgumentParser(prog="sysid", description="Fit the heli rig model to recorded bags (output error, multiple shooting).")
    ap.add_argument("--bag", action="append", required=True, help="rosbag2 folder (repeatable)")
    ap.add_argument("--held-out", action="append", default=[], help="bag scored but not fitted (repeatable)")
    ap.add_argument("--model-file", required=True, help="prior model YAML (belt_cpx.yaml schema)")
    ap.add_argument("--out", required=True, help="output folder (model.yaml, report.md, plots)")
    ap.add_argument("--fit", default=",".join(P.DEFAULT_SET), help="comma list of candidate parameters to consider")
    ap.add_argument("--seg-len", type=int, default=50, help="samples per shooting segment (50 = 1 s)")
    ap.add_argument("--skip", type=float, default=3.0, help="s skipped at the start of each bag (hold, alignment)")
    ap.add_argument("--max-rel-ci", type=float, default=0.5, help="separable: 95 %% half-width below this fraction of the value")
    ap.add_argument("--max-nfev", type=int, default=20, help="Levenberg-Marquardt iterations per round")
    ap.add_argument("--prior-uncertainty", type=float, default=0.3,
                    help="held parameters: prior right within +-this fraction (uniform)")
    ap.add_argument("--sigma-att", type=float, default=2.0, help="deg, weight of the estimator's attitude residuals (gyro: 0.0066 rad/s)")
    ap.add_argument("--no-progress", action="store_true")
    return ap.parse_args(argv)


def run(a: argparse.Namespace) -> tuple[Path, FitResult]:
    """Fit and write; -> (output folder, fit). Raises cli.InputError on bad input (before any fit),
    cli.Failed when the fitted model is refused."""
    from tqdm import tqdm

    from heli_sysid.fit import fit
    from heli_sysid.report import write_report

    w0 = time.perf_counter()
    base_path = Path(a.model_file)
    with cli.inputs("--model-file"):  # the path is in the message
        base = load_model_params(base_path)
    keys = [k.strip() for k in a.fit.split(",") if k.strip()]
    with cli.inputs("--fit"):
        P.check_keys(keys)
    with cli.inputs():  # BagInputError names the bag
        recs = [load(b) for b in a.bag]
        held_out = [(b, load(b)) for b in a.held_out]
    for k, (b, r) in enumerate([*zip(a.bag, recs, strict=True), *held_out]):  # how much of each run is used (bags.MIN_COVERAGE)
        print(f"sysid: {b}: {r.meta['data']}", file=sys.stderr)
        if r.meta.get("torn"):
            print(f"sysid: warning: {b} is torn, {'fitted' if k < len(recs) else 'scored'} on its readable part only", file=sys.stderr)
    out = Path(a.out).resolve()
    with cli.inputs("--out"):
        out.parent.mkdir(parents=True, exist_ok=True)
    if not (0.01 <= a.sigma_att <= 30.0):
        raise cli.InputError(f"--sigma-att must be in [0.01, 30] deg, got {a.sigma_att}")
    if not (0.0 < a.prior_uncertainty < 1.0):
        raise cli.InputError(f"--prior-uncertainty must be in (0, 1), got {a.prior_uncertainty}")
    bar = tqdm(total=a.max_nfev * 3, desc="sysid", unit="jac", disable=a.no_progress, file=sys.stderr)

    def progress(stage: str, i: int, n: int) -> None:
        bar.set_postfix_str(stage)
        bar.update(1)

    res = fit(base, recs, keys, seg_len=a.seg_len, skip_s=a.skip, max_rel_ci=a.max_rel_ci, max_nfev=a.max_nfev,
              prior_sd=a.prior_uncertainty / math.sqrt(3.0), sigma_att_deg=a.sigma_att, progress=progress)
    bar.close()
    print(f"sysid: fit of {len(recs)} bag(s), {sum(r.meta.get('duration_s', len(r) * 0.02) for r in recs):.0f} s of data, "
          f"in {res.wall_s:.1f} s ({res.iterations} batched evaluations)", file=sys.stderr)
    with cli.output_folder(out) as tmp:
        doc = load_mapping(base_path)  # as load_model_params read it
        new = P.yaml_with_values(doc, {k: res.value[k] for k in res.fitted})
        header = (f"# Fitted by sysid from {', '.join(str(b) for b in a.bag)} (prior {base_path}).\n"
                  f"# Fitted: {', '.join(res.fitted)}. Held at prior: {', '.join(res.held) or 'none'}. See report.md.\n")
        (tmp / "model.yaml").write_text(header + yaml.safe_dump(new, sort_keys=False))
        (tmp / "intervals.yaml").write_text(intervals_text(res))
        try:
            load_model_params(tmp / "model.yaml")  # loadable by the plant: physical (fit bounds keep it so)
        except ModelParamsError as e:
            raise cli.Failed(f"fitted model refused, not written: {e}") from None
        write_report(tmp, res, base, recs, [str(b) for b in a.bag], str(base_path), time.perf_counter() - w0,
                     held_out=[(str(b), r) for b, r in held_out])
    return out, res


def intervals_text(res: FitResult) -> str:
    """DIR/intervals.yaml: every fitted parameter's value and 95 % half-width (SI; with the held priors'
    uncertainty, and from the data alone), status; the held ones with their reason (what `tune --sysid` samples)."""
    from heli_sysid.report import status

    doc = {"prior_uncertainty": float(res.prior_sd * math.sqrt(3.0)),
           "parameters": {k: {"value": float(res.value[k]), "ci95": float(res.ci95[k]), "ci95_data": float(res.ci95_data[k]),
                              "status": status(res, k)} for k in res.fitted if k in res.ci95},
           "held": {k: str(why) for k, why in res.held.items()}}
    return ("# 95 % intervals of the fitted parameters (sysid; half-widths in SI, 'ci95' includes the held priors'\n"
            "# uncertainty). Held parameters keep their prior value (model.yaml). Read by `tune --sysid`.\n"
            + yaml.safe_dump(doc, sort_keys=False))


def main(argv: list[str] | None = None) -> int:
    """Entry point (console_scripts sysid): 0 ok, 2 bad input, 1 the fit failed or its model was refused
    (one line on stderr, heli_msgs_py.cli)."""
    a = parse(argv)
    t0 = time.perf_counter()

    def work() -> int:
        out, _ = run(a)
        print(f"sysid: wrote {out}/model.yaml and {out}/report.md in {time.perf_counter() - t0:.1f} s")
        return 0

    return cli.guard("sysid", a.debug, work)


if __name__ == "__main__":
    raise SystemExit(main())
