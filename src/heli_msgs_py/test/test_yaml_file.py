"""heli_msgs_py.yaml_file: untrusted YAML files refused with one line, before parsing when too large."""

from __future__ import annotations

import os

import pytest

from heli_msgs_py import yaml_file as yf


def test_reads_a_mapping(tmp_path):
    f = tmp_path / "ok.yaml"
    f.write_text("a: &x 1\nb: [1, 2]\n")  # an anchor alone is fine
    assert yf.load_mapping(f) == {"a": 1, "b": [1, 2]}


@pytest.mark.parametrize(("text", "expect"), [
    ("a: &x [1]\nb: *x\n", "alias *x not accepted"),
    ("a: !!python/name:os.system\n", "python/name"),
    ("[1, 2]\n", "got a list"),
    ("# only a comment\n", "no YAML document"),
    ("   \n", "empty file"),
    ("a: [1, 2\n", "not valid YAML"),
    ("a: 1\n---\nb: 2\n", "not valid YAML"),
    ("a: " + "[" * 100 + "]" * 100 + "\n", "nested deeper than 64"),
    ("a: " + "[" * 20000 + "]" * 20000 + "\n", "nest"),  # libyaml's own limit (1000) or ours
    ("a: [" + "0, " * 30000 + "]\n", "more than 20000 YAML nodes"),
])
def test_bad_text_one_line(tmp_path, text, expect):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(yf.YamlFileError) as e:
        yf.load_mapping(f)
    assert "\n" not in str(e.value) and str(f) in str(e.value) and expect in str(e.value), e.value


def test_size_cap_before_reading(tmp_path, monkeypatch):
    """A regular file over the cap is refused by its size (never opened); a device by reading cap + 1."""
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(yf.MAX_BYTES + 1)
    monkeypatch.setattr("builtins.open", lambda *a, **k: pytest.fail("opened a file over the cap"))
    with pytest.raises(yf.YamlFileError, match="refused unread"):
        yf.read_text(big)
    monkeypatch.undo()
    with pytest.raises(yf.YamlFileError, match="refused unparsed"):
        yf.read_text("/dev/zero")


def test_paths_that_are_not_files(tmp_path):
    with pytest.raises(yf.YamlFileError, match="no such file"):
        yf.read_text(tmp_path / "nope.yaml")
    with pytest.raises(yf.YamlFileError, match="is a directory"):
        yf.read_text(tmp_path)
    f = tmp_path / "bin.yaml"
    f.write_bytes(os.urandom(16) + b"\xff")
    with pytest.raises(yf.YamlFileError, match="not UTF-8"):
        yf.load_mapping(f)
