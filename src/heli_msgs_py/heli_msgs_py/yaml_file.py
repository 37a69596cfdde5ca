"""Reading a user's YAML file (model, sensor, calibration, params files) without trusting it; no ROS.

:func:`read_text` refuses what is not a readable regular-size text file *before* parsing:
a missing path, a directory, more than ``max_bytes`` (a regular file by its size, a device
such as /dev/zero or a pipe by reading at most ``max_bytes + 1``), bytes that are not UTF-8.
:func:`load_mapping` parses with PyYAML's safe loader (no ``!!python/...`` tags), refuses
aliases (``*name``: a billion-laughs file is a few hundred bytes that expand to 10^9 nodes
for every consumer that walks it), more than ``MAX_NODES`` nodes or ``MAX_DEPTH`` levels (both
counted by the parser before anything is built) and wants a mapping at the top. Every refusal is one
:class:`YamlFileError` line naming the file.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

import yaml

MAX_BYTES = 1 << 20  # 1 MiB: belt_cpx.yaml is 7 kB, a params file a few kB
MAX_NODES = 20_000  # YAML events (scalars, collections): belt_cpx.yaml has ~200, a params file < 2000
MAX_DEPTH = 64  # nesting levels: the project's files have <= 5


class YamlFileError(ValueError):
    """A YAML file the tool cannot use; the message is one line and names the file."""


def one_line(e: BaseException | str, limit: int = 300) -> str:
    """An exception's (or any) message on one line, at most ``limit`` characters."""
    s = " ".join(str(e).split()) or type(e).__name__
    return s if len(s) <= limit else s[: limit - 3] + "..."


def read_text(path: str | os.PathLike, max_bytes: int = MAX_BYTES) -> str:
    """The UTF-8 text of ``path``; YamlFileError (one line) for anything unusable, before any parse."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise YamlFileError(f"{p}: no such file") from None
    except OSError as e:
        raise YamlFileError(f"{p}: {one_line(e.strerror or e)}") from None
    if stat.S_ISDIR(st.st_mode):
        raise YamlFileError(f"{p}: is a directory, not a file")
    if stat.S_ISREG(st.st_mode) and st.st_size > max_bytes:
        raise YamlFileError(f"{p}: {st.st_size} bytes, more than the {max_bytes} accepted (refused unread)")
    try:
        with open(p, "rb") as f:
            data = f.read(max_bytes + 1)  # a device (/dev/zero) or a pipe has no size: read one byte past the cap
    except OSError as e:
        raise YamlFileError(f"{p}: {one_line(e.strerror or e)}") from None
    if len(data) > max_bytes:
        raise YamlFileError(f"{p}: more than the {max_bytes} bytes accepted (refused unparsed)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise YamlFileError(f"{p}: not UTF-8 text (byte {e.start}: {data[e.start:e.start + 1]!r})") from None


_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when the wheel has it: the safe loader in C


def _yaml_problem(e: yaml.YAMLError) -> str:
    """'problem at line L, column C' of a PyYAML error (one line)."""
    mark = getattr(e, "problem_mark", None)
    problem = getattr(e, "problem", None)
    if problem and mark is not None:
        return f"{one_line(problem)} at line {mark.line + 1}, column {mark.column + 1}"
    return one_line(e)


def _scan(text: str, where: str, max_nodes: int, max_depth: int) -> None:
    """One pass over the YAML events (the parser alone, nothing built): YamlFileError at the first
    alias, past ``max_nodes`` events or ``max_depth`` levels of nesting, so what is then built is
    small (building is ~40 us a node: a 1 MiB list of 190 000 numbers took 8-28 s on a busy host)."""
    depth = 0
    for n, ev in enumerate(yaml.parse(text, Loader=_LOADER), start=1):
        if isinstance(ev, yaml.AliasEvent):
            line = ev.start_mark.line + 1 if ev.start_mark is not None else "?"
            raise YamlFileError(f"{where}: not valid YAML: YAML alias *{ev.anchor} not accepted at line {line}")
        if isinstance(ev, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            depth += 1
            if depth > max_depth:
                raise YamlFileError(f"{where}: YAML nested deeper than {max_depth} levels (refused unbuilt)")
        elif isinstance(ev, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
            depth -= 1
        if n > max_nodes:
            raise YamlFileError(f"{where}: more than {max_nodes} YAML nodes (refused unbuilt)")


def parse(text: str, where: str, max_nodes: int = MAX_NODES, max_depth: int = MAX_DEPTH) -> Any:
    """The YAML document of ``text`` (safe loader: no ``!!python`` tags; no aliases; at most
    ``max_nodes`` nodes, ``max_depth`` levels); YamlFileError (one line) naming ``where``."""
    try:
        _scan(text, where, max_nodes, max_depth)
        return yaml.load(text, Loader=_LOADER)  # noqa: S506 - the safe loader (C or Python)
    except YamlFileError:
        raise
    except yaml.YAMLError as e:
        raise YamlFileError(f"{where}: not valid YAML: {_yaml_problem(e)}") from None
    except (ValueError, OverflowError, RecursionError) as e:  # e.g. an int of 10^5 digits
        raise YamlFileError(f"{where}: YAML not readable: {type(e).__name__}: {one_line(e, 120)}") from None


def load_mapping(path: str | os.PathLike, max_bytes: int = MAX_BYTES) -> dict[str, Any]:
    """The top-level mapping of the YAML file ``path`` (read by :func:`read_text`, parsed by :func:`parse`)."""
    text = read_text(path, max_bytes)
    if not text.strip():
        raise YamlFileError(f"{path}: empty file")
    doc = parse(text, str(path))
    if doc is None:
        raise YamlFileError(f"{path}: no YAML document (only comments)")
    if not isinstance(doc, dict):
        raise YamlFileError(f"{path}: expected a mapping at the top level, got a {type(doc).__name__}")
    return doc
