"""The ``hexaid`` command line: parse, call the library, print.  No science here.

Each command lives in its own module ``hexaid/cli/<command>.py`` with
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
Modules import the heavy libraries inside ``func`` so that start-up stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
from typing import Sequence

from hexaid import __version__
from hexaid.errors import HexaidError

__all__ = ["main", "console_main", "COMMANDS"]

#: command modules in the order ``hexaid --help`` lists them
COMMANDS = ("info", "ident", "replay", "tau", "report", "simulate", "batch")

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3


#: a number as an option value, negative and in exponent form too (``--tau -1e-3``)
_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.I)


class _Parser(argparse.ArgumentParser):
    """argparse with negative numbers in any form as values and one-line usage errors."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NUMBER

    def error(self, message: str):  # one line on stderr, exit 2
        print(f"hexaid: error: {self.prog}: {' '.join(message.split())} (see {self.prog} "
              "--help)", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="hexaid",
        description="Identification, DOB replay, tau analysis and acceptance reports "
        "for multirotor flight logs (PX4 ULog, MAVLink tlog/bin, ROS 2 MCAP).",
    )
    parser.add_argument("--version", action="version", version=f"hexaid {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"hexaid.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"hexaid.cli.{name}":
                raise
            continue  # command not built yet
        mod.register(sub)
    from hexaid.cli.helptext import use_plain_help

    use_plain_help(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 failed acceptance check, 2 bad input,
    3 internal error)."""
    from hexaid.cli.startup import skip_scipy_array_api_notes
    from hexaid.parallel import reuse_freed_memory, single_threaded_blas

    single_threaded_blas()      # before numpy loads (hexaid.parallel: BLAS threads cost more)
    reuse_freed_memory()        # freed arrays reused, not returned (hexaid.parallel: page faults)
    skip_scipy_array_api_notes()  # before scipy loads (hexaid.cli.startup: docstrings' CPU)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help/--version exit 0, usage errors exit 2
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    from hexaid.cli.common import guard_paths, is_quiet, numeric_warnings
    from hexaid.progress import disabled

    try:
        with disabled(is_quiet(args)), numeric_warnings() as caught:
            guard_paths(args)
            code = int(args.func(args) or 0)
        for line in caught:
            print(f"hexaid: warning: {line}", file=sys.stderr)
        return code
    except HexaidError as exc:
        print(f"hexaid: error: {_naming_the_input(exc, args)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("hexaid: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        if exc.filename is None:
            return _internal(exc)
        # the file system said no (permissions, a vanished file): bad input, not a bug
        name = os.fsdecode(exc.filename) if isinstance(exc.filename, bytes) else exc.filename
        print(f"hexaid: error: {name}: {exc.strerror or type(exc).__name__}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:  # a bug: one line, the traceback in a file
        return _internal(exc)


def _naming_the_input(exc: HexaidError, args) -> str:
    """The error's line, prefixed with the command's LOG when it names no file or option."""
    line = exc.one_line()
    log = getattr(args, "log", None) or getattr(args, "target", None)
    if exc.path is None and log and not line.startswith("--") and str(log) not in line:
        return f"{log}: {line}"
    return line


def _internal(exc: BaseException) -> int:
    """Exit 3 for a bug: one line, the traceback saved to a temporary file (or shown with
    ``HEXAID_DEBUG=1``)."""
    import tempfile
    import traceback

    if os.environ.get("HEXAID_DEBUG"):
        raise exc
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    where = "not saved"
    try:
        fd, path = tempfile.mkstemp(prefix="hexaid-traceback-", suffix=".txt")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(f"hexaid {__version__}\nargv: {sys.argv!r}\n\n{text}")
        where = f"saved to {path}"
    except OSError:
        pass
    msg = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
    print(f"hexaid: internal error: {msg} (traceback {where}; please report it)",
          file=sys.stderr)
    return EXIT_INTERNAL


def console_main() -> None:
    """Entry point of the ``hexaid`` console script (and ``python -m hexaid``).

    When the command has returned and left nothing running (:func:`_nothing_running`), the
    process ends at once (``os._exit`` after flushing stdout and stderr): the interpreter's
    own teardown, freeing every array and module one by one, took 0.2-0.3 s after the
    report of the 60-minute benchmark flight had written its last file.  Its files are
    closed by then (written through ``with`` blocks, :mod:`hexaid.io.atomic`).
    """
    code = main()
    if _nothing_running():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def _nothing_running() -> bool:
    """No other thread, no child process of :mod:`multiprocessing` and no Dask client
    (their shutdown belongs to the interpreter's exit, which ``os._exit`` skips)."""
    import threading

    if threading.active_count() > 1 or any(m in sys.modules for m in ("distributed", "dask")):
        return False
    mp = sys.modules.get("multiprocessing")
    return mp is None or not mp.active_children()
