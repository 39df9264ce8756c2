"""The ``hexaid`` command line: parse, call the library, print.  No science here.

Each command lives in its own module ``hexaid/cli/<command>.py`` with
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.
Modules import the heavy libraries inside ``func`` so that start-up stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import Sequence

from hexaid import __version__
from hexaid.errors import HexaidError

__all__ = ["main", "console_main", "COMMANDS"]

#: command modules in the order ``hexaid --help`` lists them
COMMANDS = ("info", "ident", "replay", "tau", "report", "simulate", "batch")

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 1 failed acceptance check, 2 bad input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help/--version exit 0, usage errors exit 2
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    from hexaid.cli.common import is_quiet
    from hexaid.progress import disabled

    try:
        with disabled(is_quiet(args)):  # no progress bars when the JSON goes to stdout
            return int(args.func(args) or 0)
    except HexaidError as exc:
        print(f"hexaid: error: {exc.one_line()}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("hexaid: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # never a traceback on the terminal; HEXAID_DEBUG=1 shows it
        if os.environ.get("HEXAID_DEBUG"):
            raise
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())
        print(f"hexaid: error: unexpected failure ({msg}); set HEXAID_DEBUG=1 for details",
              file=sys.stderr)
        return EXIT_BAD_INPUT


def console_main() -> None:
    """Entry point of the ``hexaid`` console script."""
    sys.exit(main())
