"""tune's command line (issue 24): bad input -> one line, exit 2, nothing written; an unmeetable spec -> exit 1, best gains written."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from heli_bringup import param_io
from heli_bringup.tune import NODE_FQN, main
from heli_controller.config import default_params_file, load_params
from heli_model_sim.model_params import default_model_file

ROOT = Path(__file__).resolve().parents[3]
FAST = ["--evals", "3", "--models", "1", "--budget", "0", "--no-progress"]


def _one_error_line(err: str) -> str:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, lines
    assert "Traceback" not in err
    return lines[0]


def test_model_file_of_another_schema_exit_2_nothing_written(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["--controller", "pid", "--model-file", str(default_params_file()), "--out", str(out), *FAST])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2 and line.startswith("tune: error: --model-file") and not out.exists()
    assert not list(tmp_path.iterdir())


def test_sysid_folder_without_intervals_exit_2_nothing_written(tmp_path, capsys):
    twin = tmp_path / "twin"
    twin.mkdir()
    shutil.copy(default_model_file(), twin / "model.yaml")
    out = tmp_path / "out"
    rc = main(["--controller", "pid", "--sysid", str(twin), "--out", str(out), *FAST])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2 and "intervals" in line and not out.exists()
    (twin / "intervals.yaml").write_text("parameters: {}\n")
    rc = main(["--controller", "pid", "--sysid", str(twin), "--out", str(out), *FAST])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2 and "95 % intervals" in line and not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["twin"]  # no temporary folder left beside --out either


@pytest.mark.parametrize(("args", "what"), [
    (["--controller", "nope"], "unknown controller type"),
    (["--controller", "pid", "--gains", "roll.derivative_on"], "not a tunable"),
    (["--controller", "pid", "--delay", "-1"], "--delay"),
    (["--controller", "pid", "--starts", "-1"], "--starts"),
    (["--controller", "pid", "--nonlinear-evals", "-1"], "--nonlinear-evals"),
    (["--controller", "pid", "--start-decades", "0"], "--start-decades"),
    (["--controller", "pid", "--prefilter"], "--prefilter"),
    (["--controller", "pid", "--design-delay"], "--design-delay"),
    (["--controller", "pid", "--rate-feedforward"], "--rate-feedforward"),
    (["--controller", "lqr", "--lead"], "--lead: only the pid"),
    (["--controller", "pid", "--lead", "heave"], "--lead: unknown axis"),
    (["--controller", "pid", "--margin-aim", "nan", "55"], "--margin-aim"),
])
def test_bad_options_exit_2(tmp_path, capsys, args, what):
    out = tmp_path / "out"
    rc = main([*args, "--out", str(out), *FAST])
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2 and what in line and not out.exists()


def test_prefilter_adds_the_lqr_reference_filter_knob(tmp_path):
    from heli_bringup import tune
    from heli_bringup import tuning as T

    ks = tune.read_inputs(tune.parse(["--controller", "lqr", "--prefilter", "--out", str(tmp_path / "o")]))[4]
    assert [k.label for k in ks if k.axis is None] == [T.LQR_PREFILTER]
    ks = tune.read_inputs(tune.parse(["--controller", "lqr", "--prefilter", "--filter", "--out", str(tmp_path / "o")]))[4]
    assert [k.label for k in ks if k.axis is None] == [T.LQR_RATE_FILTER, T.LQR_PREFILTER]
    assert not (tmp_path / "o").exists()


def test_design_delay_sets_the_lqr_design_and_gains_yaml_carries_it(tmp_path):
    from heli_bringup import tune
    from heli_bringup import tuning as T

    v, ks = tune.read_inputs(tune.parse(["--controller", "lqr", "--design-delay", "--out", str(tmp_path / "o")]))[3:5]
    assert v[T.LQR_DESIGN_DELAY] == 1 and T.LQR_DESIGN_DELAY not in [k.name for k in ks]  # a setting, not a knob
    back = param_io.load(param_io.dump(NODE_FQN, T.gain_params(v, ks)), NODE_FQN)
    assert back[T.LQR_DESIGN_DELAY] == 1 and isinstance(back[T.LQR_DESIGN_DELAY], int)
    v0, ks0 = tune.read_inputs(tune.parse(["--controller", "lqr", "--out", str(tmp_path / "o")]))[3:5]
    assert v0[T.LQR_DESIGN_DELAY] == 0 and T.LQR_DESIGN_DELAY not in T.gain_params(v0, ks0)  # default: not written


def test_rate_feedforward_turns_the_prefilter_on_and_gains_yaml_carries_both(tmp_path):
    """--rate-feedforward: lqr.reference_rate_feedforward true and the prefilter at RATE_FEEDFORWARD_PREFILTER_S where it
    was off; gains.yaml carries both (a setting each; the prefilter a knob with --prefilter) and loads back typed."""
    from heli_bringup import tune
    from heli_bringup import tuning as T

    v, ks = tune.read_inputs(tune.parse(["--controller", "lqr", "--rate-feedforward", "--out", str(tmp_path / "o")]))[3:5]
    assert v[T.LQR_RATE_FEEDFORWARD] is True and v[T.LQR_PREFILTER] == T.RATE_FEEDFORWARD_PREFILTER_S
    assert T.LQR_PREFILTER not in [k.name for k in ks]  # fixed unless --prefilter
    back = param_io.load(param_io.dump(NODE_FQN, T.gain_params(v, ks)), NODE_FQN)
    assert back[T.LQR_RATE_FEEDFORWARD] is True and back[T.LQR_PREFILTER] == T.RATE_FEEDFORWARD_PREFILTER_S
    v, ks = tune.read_inputs(tune.parse(["--controller", "lqr", "--rate-feedforward", "--prefilter", "--out", str(tmp_path / "o")]))[3:5]
    assert [k.name for k in ks if k.axis is None] == [T.LQR_PREFILTER]
    v0, ks0 = tune.read_inputs(tune.parse(["--controller", "lqr", "--out", str(tmp_path / "o")]))[3:5]
    assert not ({T.LQR_RATE_FEEDFORWARD, T.LQR_PREFILTER} & set(T.gain_params(v0, ks0)))  # defaults: not written
    assert not (tmp_path / "o").exists()


def test_lead_adds_roll_and_pitch_lead_knobs_starting_at_the_flybar_time_constant(tmp_path):
    from heli_bringup import tune
    from heli_bringup import tuning as T

    _, _, _, v, ks, _ = tune.read_inputs(tune.parse(["--controller", "pid", "--out", str(tmp_path / "o")]))
    assert [k.label for k in ks] == list(T.PRESETS["pid"]) and v["roll.lead_time_constant"] == 0.0  # default: no lead
    _, _, _, v, ks, _ = tune.read_inputs(tune.parse(["--controller", "pid", "--lead", "--out", str(tmp_path / "o")]))
    assert [k.label for k in ks] == [*T.PRESETS["pid"], *T.lead_knobs(v, ("roll", "pitch"))]
    assert v["roll.lead_time_constant"] == v["pitch.lead_time_constant"] == T.LEAD_START_S and v["yaw.lead_time_constant"] == 0.0
    _, _, _, v, ks, _ = tune.read_inputs(tune.parse(["--controller", "pid", "--lead", "yaw", "--out", str(tmp_path / "o")]))
    assert [k.label for k in ks][-2:] == ["yaw.lead_time_constant", "yaw.lead_ratio"] and v["roll.lead_time_constant"] == 0.0
    assert not (tmp_path / "o").exists()


def _tune_with_spec(tmp_path: Path, text: str) -> tuple[int, Path]:
    """tune --controller pid with a spec file of ``text``: (exit code, its --out folder)."""
    spec, out = tmp_path / "spec.yaml", tmp_path / "out"
    spec.write_text(text)
    return main(["--controller", "pid", "--spec", str(spec), "--out", str(out), *FAST]), out


def test_bad_spec_exit_2(tmp_path, capsys):
    rc, out = _tune_with_spec(tmp_path, "roll: {overshoot_pct: -1, settling_s: 2.5, settling_band_pct: 5, ess_deg: 0.3}\n"
                                        "gain_margin_db: 6\nphase_margin_deg: 45\n")
    line = _one_error_line(capsys.readouterr().err)
    assert rc == 2 and "--spec" in line and "overshoot_pct" in line and not out.exists()


def test_unmeetable_spec_writes_best_gains_names_misses_exit_1(tmp_path, capsys):
    rc, out = _tune_with_spec(tmp_path, "yaw: {overshoot_pct: 0.0, settling_s: 0.05, settling_band_pct: 1.0, ess_deg: 0.0}\n"
                                        "gain_margin_db: 60.0\nphase_margin_deg: 89.0\n")
    cap = capsys.readouterr()
    assert rc == 1
    assert "tune: spec not met: yaw step at" in cap.err and "tune: spec not met: yaw loop: phase margin" in cap.err
    assert "tune: failed:" in cap.err
    text = (out / "gains.yaml").read_text()
    vals = param_io.load(text, NODE_FQN)
    # only the judged axis' gains, with the D on the body rates (tune's default for the pid)
    assert set(vals) == {"yaw.p", "yaw.i", "yaw.d", "yaw.derivative_on", "controller.type"}
    assert vals["yaw.derivative_on"] == "rate"
    assert text.splitlines()[2] == f"{NODE_FQN}:"
    merged = load_params(default_params_file(), out / "gains.yaml")  # a params file the node loads
    assert merged["yaw.p"] == pytest.approx(vals["yaw.p"])
    report = (out / "report.md").read_text()
    assert "NOT MET: yaw step at" in report and "| yaw.p |" in report
    assert "## Coupling, nominal model" in report and "| yaw | roll | 30.0 |" in report  # yaw held while roll steps
    assert (out / "steps.png").stat().st_size > 1000


@pytest.mark.node
def test_installed_executable_bad_model_one_line_exit_2(tmp_path):
    """`scripts/heli-run heli_bringup tune` (the installed console script, what `ros2 run` runs): a model
    file of another schema -> one line on stderr, exit 2, nothing written."""
    out = tmp_path / "out"
    p = subprocess.run([str(ROOT / "scripts" / "heli-run"), "heli_bringup", "tune", "--controller", "pid",
                        "--model-file", str(default_params_file()), "--out", str(out), *FAST],
                       capture_output=True, text=True, timeout=60)
    line = _one_error_line(p.stderr)
    assert p.returncode == 2 and line.startswith("tune: error: --model-file") and p.stdout == ""
    assert not list(tmp_path.iterdir())
