"""Error plumbing of the project's command-line tools (no ROS): one line per bad input, exit codes.

The rule (DESIGN.md "Command-line tools", docs/INTERFACES.md): exit 2 = input the tool cannot use
(unreadable, wrong schema, out of range), found before anything runs; exit 1 = the work ran and
something failed or was refused. No traceback unless ``--debug``. A tool:

    ap = cli.ArgumentParser(prog="sysid", ...)     # adds --debug; a usage error is one line, exit 2
    a = ap.parse_args(argv)
    return cli.guard("sysid", a.debug, lambda: work(a))

and inside ``work`` checks its inputs first, within ``with cli.inputs("--model-file"):`` (an
OSError / ValueError there becomes :class:`InputError`, exit 2) or by raising InputError itself.
Anything else that escapes ``work`` is a failure of the work: one line, exit 1.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NoReturn

from heli_msgs_py.yaml_file import one_line

EXIT_INPUT = 2  # input the tool cannot use, found before anything ran
EXIT_FAILED = 1  # the work ran and something failed or was refused


class InputError(Exception):
    """Input the tool cannot use (one line); exit 2."""


class Failed(Exception):
    """The work ran and something failed or was refused (one line); exit 1."""


@contextmanager
def inputs(what: str = "") -> Iterator[None]:
    """Errors of reading/checking an input (OSError, ValueError and their subclasses: YAML,
    model and bag errors; TypeError: a value of a type the input cannot take) become InputError,
    prefixed with ``what`` (e.g. '--model-file')."""
    try:
        yield
    except InputError:
        raise
    except (OSError, ValueError, TypeError) as e:
        raise InputError(f"{what}: {one_line(e)}" if what else one_line(e)) from e


@contextmanager
def output_folder(out: Path) -> Iterator[Path]:
    """A new folder beside ``out`` to write a tool's output in; when the block ends it takes the
    place of ``out`` whole (an old ``out`` removed after the rename), on an exception it is removed
    and ``out`` is left as it was (a tool refused half-way writes nothing)."""
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        yield tmp
        if out.exists():
            old = out.with_name(f".{out.name}.old.{os.getpid()}")
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


class ArgumentParser(argparse.ArgumentParser):
    """argparse with ``--debug`` and one-line usage errors ('prog: error: ... (--help: usage)', exit 2)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.add_argument("--debug", action="store_true", help="on an error, print the traceback too")

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_INPUT, f"{self.prog}: error: {one_line(message)} (--help: usage)\n")


def guard(prog: str, debug: bool, work: Callable[[], int | None]) -> int:
    """Run ``work``; -> its exit code (None: 0). InputError -> one line on stderr, 2; Failed or any
    other exception -> one line, 1 ('internal error' and the type for an unexpected one). With
    ``debug`` the traceback is printed before the line. KeyboardInterrupt / SystemExit pass."""
    try:
        rc = work()
    except InputError as e:
        err, line, rc = e, f"{prog}: error: {one_line(e)}", EXIT_INPUT
    except Failed as e:
        err, line, rc = e, f"{prog}: failed: {one_line(e)}", EXIT_FAILED
    except Exception as e:  # noqa: BLE001 - the one place a CLI turns a crash into one line
        err, line, rc = e, f"{prog}: internal error: {type(e).__name__}: {one_line(e)} (--debug: traceback)", EXIT_FAILED
    else:
        return 0 if rc is None else rc
    if debug:
        traceback.print_exception(err, file=sys.stderr)
    print(line, file=sys.stderr, flush=True)
    return rc
