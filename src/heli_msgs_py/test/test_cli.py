"""heli_msgs_py.cli: exit 2 with one line for bad input, 1 for a failed work, traceback only with --debug."""

from __future__ import annotations

import pytest

from heli_msgs_py import cli


def _bad_file() -> int:
    with cli.inputs("--model-file"):
        raise ValueError("m.yaml: body.mass: must be finite,\n got nan")


def _crash() -> int:
    return {}["x"]


@pytest.mark.parametrize(("work", "rc", "line"), [
    (lambda: 0, 0, None),
    (lambda: None, 0, None),
    (lambda: 3, 3, None),
    (_bad_file, 2, "tool: error: --model-file: m.yaml: body.mass: must be finite, got nan"),
    (lambda: (_ for _ in ()).throw(cli.InputError("--out exists")), 2, "tool: error: --out exists"),
    (lambda: (_ for _ in ()).throw(cli.Failed("node rejected roll.p")), 1, "tool: failed: node rejected roll.p"),
    (_crash, 1, "tool: internal error: KeyError: 'x' (--debug: traceback)"),
])
def test_guard_exit_codes_and_one_line(capsys, work, rc, line):
    assert cli.guard("tool", False, work) == rc
    err = capsys.readouterr().err
    assert err.splitlines() == ([line] if line else [])


def test_debug_prints_the_traceback_then_the_line(capsys):
    assert cli.guard("tool", True, _bad_file) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "Traceback (most recent call last):" and "ValueError" in "\n".join(err)
    assert err[-1].startswith("tool: error: --model-file: m.yaml")


def test_inputs_leaves_other_errors_alone():
    with pytest.raises(KeyError), cli.inputs("x"):
        raise KeyError("not an input error")


def test_parser_usage_error_one_line(capsys):
    ap = cli.ArgumentParser(prog="tool")
    ap.add_argument("--n", type=int)
    with pytest.raises(SystemExit) as e:
        ap.parse_args(["--n", "many"])
    assert e.value.code == 2
    assert capsys.readouterr().err.splitlines() == ["tool: error: argument --n: invalid int value: 'many' (--help: usage)"]
    assert ap.parse_args(["--debug"]).debug is True


def test_output_folder_replaces_the_old_one_whole_or_leaves_it(tmp_path):
    out = tmp_path / "out"
    with cli.output_folder(out) as d:
        (d / "a.txt").write_text("1")
        assert not out.exists()  # nothing at out until the block ends
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]
    with pytest.raises(cli.Failed), cli.output_folder(out) as d:
        (d / "b.txt").write_text("2")
        raise cli.Failed("refused half-way")
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]  # the old one as it was
    with cli.output_folder(out) as d:
        (d / "c.txt").write_text("3")
    assert sorted(p.name for p in out.iterdir()) == ["c.txt"]  # replaced whole, not merged
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left
