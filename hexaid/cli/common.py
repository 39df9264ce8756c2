"""Helpers shared by the CLI commands: JSON output, flight/vehicle loading, progress."""

from __future__ import annotations

import contextlib
import json
import sys
import warnings
from pathlib import Path
from typing import Any

from hexaid.errors import DataQualityWarning, Notice

__all__ = ["add_json_option", "add_vehicle_option", "emit_json", "load_vehicle", "is_quiet",
           "add_mass_option", "vehicle_or_default", "OUTPUT_OPTIONS", "guard_paths",
           "numeric_warnings", "with_caught_warnings", "check_options", "OPTION_RANGES"]

#: one-line numeric/library warnings of the running command (see numeric_warnings)
_CAUGHT: list[str] = []


def add_json_option(p) -> None:
    p.add_argument("--json", metavar="PATH|-", default=None,
                   help="write the machine-readable result as JSON to PATH, or '-' for stdout")


def add_vehicle_option(p) -> None:
    p.add_argument("--vehicle", metavar="FILE", default=None,
                   help="vehicle file (TOML); default vehicle.toml in the flight folder")
    add_mass_option(p)


def add_mass_option(p) -> None:
    """``--mass-kg KG`` (every command that takes a log; DESIGN.md)."""
    p.add_argument("--mass-kg", metavar="KG", type=float, default=None, dest="mass_kg",
                   help="vehicle mass [kg] (overrides the vehicle file's); not needed for "
                   "what is per unit mass (d̂ in m/s², K_mps2, delays, tau), only for newtons")


def emit_json(result: Any, dest: str | None) -> None:
    """Write ``result`` as JSON to ``dest`` ('-' = stdout), atomically for a file."""
    if dest is None:
        return
    from hexaid.jsonable import to_jsonable  # numpy: not at CLI start-up

    if isinstance(result, dict) and _CAUGHT:
        result = dict(result, warnings=with_caught_warnings(result.get("warnings") or []))
    if isinstance(result, dict) and isinstance(result.get("warnings"), list):
        from hexaid.errors import notice_records

        result = dict(result, warning_records=notice_records(result["warnings"]))
    text = json.dumps(to_jsonable(result), indent=2, sort_keys=False) + "\n"
    if dest == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        from hexaid.io.atomic import atomic_write_text

        atomic_write_text(dest, text)


def load_vehicle(path: str | Path | None, required: bool = False):
    """The vehicle file at ``path`` or None; :class:`InputError` when required and missing."""
    from hexaid.errors import InputError
    from hexaid.io.vehicle import Vehicle

    if path is None:
        if required:
            raise InputError("this command needs a vehicle file: pass --vehicle FILE or put "
                             "vehicle.toml in the flight folder")
        return None
    return Vehicle.load(path)


def is_quiet(args) -> bool:
    """True when the JSON goes to stdout (no tables, no progress bars there)."""
    return getattr(args, "json", None) == "-"


def vehicle_or_default(path: str | Path | None, mass_kg: float | None = None):
    """The vehicle file at ``path`` (or a blank :class:`~hexaid.io.vehicle.Vehicle` when
    there is none), with ``mass_kg`` [kg] from ``--mass-kg`` when given."""
    from hexaid.errors import InputError
    from hexaid.io.vehicle import Vehicle

    vehicle = Vehicle.load(path) if path is not None else Vehicle()
    if mass_kg is not None:
        if not mass_kg > 0:
            raise InputError(f"--mass-kg {mass_kg:g} must be positive")
        vehicle = vehicle.replace(mass_kg=float(mass_kg))
    return vehicle


#: per command, the options that name outputs: (attribute, option, is a folder)
OUTPUT_OPTIONS: dict[str, tuple[tuple[str, str, bool], ...]] = {
    "info": (("json", "--json", False),),
    "ident": (("json", "--json", False), ("plot", "--plot", True),
              ("save_vehicle", "--save-vehicle", False)),
    "replay": (("out", "--out", False), ("plot", "--plot", True), ("json", "--json", False)),
    "tau": (("plot", "--plot", False), ("json", "--json", False)),
    "report": (("out", "--out", True), ("json", "--json", False)),
    "batch": (("out", "--out", True), ("json", "--json", False)),
    "simulate": (("out", "--out", True),),
}


def _inputs(args) -> list[Path]:
    """Every file the command will read (the flight folder resolved), each checked to be a
    regular file before anything opens it."""
    from hexaid.io.folder import resolve_flight
    from hexaid.io.paths import check_input_file

    files: list[Path] = []
    log = getattr(args, "log", None)
    if args.command == "tau" and getattr(args, "td", None) is not None:
        log = None           # tau --td with a LOG too: the command itself refuses that
    if log is not None and args.command != "batch":
        if Path(log).suffix.lower() == ".csv" and not Path(log).is_dir():
            files.append(check_input_file(log, "load-cell file"))
        else:
            paths = resolve_flight(log, loadcell=getattr(args, "loadcell", None),
                                   vehicle=getattr(args, "vehicle", None))
            files.append(check_input_file(paths.log, "log"))
            for p, what in ((paths.loadcell, "load-cell file"), (paths.vehicle, "vehicle file")):
                if p is not None:
                    files.append(check_input_file(p, what))
    else:
        for attr, what in (("loadcell", "load-cell file"), ("vehicle", "vehicle file")):
            if getattr(args, attr, None):
                files.append(check_input_file(getattr(args, attr), what))
    if getattr(args, "criteria", None):
        files.append(check_input_file(args.criteria, "criteria file"))
    return files


def guard_paths(args) -> None:
    """Check the command's inputs and outputs before any work (DESIGN.md: never destroy).

    Inputs must be regular files; every output must be a usable destination, must not be
    an input, must not be a folder holding an input and must not be another output.

    Raises
    ------
    InputError
        One line naming the option, the path and the problem.
    """
    from hexaid.io.paths import check_output_dir, check_output_file, check_overlap, probe_writable

    check_options(args)
    outputs = []
    for attr, option, is_dir in OUTPUT_OPTIONS.get(args.command, ()):
        value = getattr(args, attr, None)
        if value is None or (attr == "json" and value == "-"):
            continue
        value = str(value)
        (check_output_dir if is_dir else check_output_file)(value, option)
        outputs.append((option, value, is_dir))
    if not outputs:
        if args.command != "batch":
            _inputs(args)
        return
    inputs = _inputs(args)
    if args.command == "batch":
        target = str(args.target)
        from hexaid.batch.discover import has_glob

        if has_glob(target):  # the fixed folder part of the pattern
            parts = Path(target).parts
            cut = next((i for i, s in enumerate(parts) if has_glob(s)), len(parts))
            target = str(Path(*parts[:cut])) if cut else "."
        inputs.append(Path(target))
    check_overlap(inputs, outputs)
    for option, value, is_dir in outputs:
        probe_writable(value, option, is_dir)


@contextlib.contextmanager
def numeric_warnings():
    """Catch Python warnings (numpy/scipy RuntimeWarnings, library warnings) of a command.

    Yields the list of their one-line texts (de-duplicated); nothing is printed raw to
    stderr.  :func:`emit_json` adds them to a result's ``"warnings"``; the CLI prints them
    as ``hexaid: warning: ...`` lines.
    """
    _CAUGHT.clear()

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        if issubclass(category, DataQualityWarning):
            return          # the results hold these already (their warnings lists)
        where = Path(str(filename)).name
        if issubclass(category, RuntimeWarning):
            text = Notice("numeric-problem", f"numeric problem in the computation "
                          f"({' '.join(str(message).split())}, {where}:{lineno}); results may "
                          "be degraded")
        else:
            text = " ".join(str(message).split())
        if text not in _CAUGHT:
            _CAUGHT.append(text)

    with warnings.catch_warnings():
        warnings.simplefilter("default")
        # an unclosed file collected now may be anyone's (a caller's, in a notebook or a
        # test); it says nothing about this command's numbers
        warnings.simplefilter("ignore", ResourceWarning)
        warnings.showwarning = show
        yield _CAUGHT


def with_caught_warnings(warnings_: list[str]) -> list[str]:
    """``warnings_`` followed by the one-line warnings :func:`numeric_warnings` caught so far
    in this command that it does not hold yet (for :func:`emit_json` and the report's files)."""
    return [*warnings_, *(w for w in _CAUGHT if w not in warnings_)]


#: numeric options (attribute -> option, low, high, low inclusive); every value finite
OPTION_RANGES: dict[str, tuple[str, float, float, bool]] = {
    "tau": ("--tau", 0.0, 60.0, False),
    "td": ("--td", 0.0, 10.0, False),
    "td_ci95": ("--td-ci95", -10.0, 10.0, True),
    "a": ("--a", -1e9, 1e9, True),
    "b": ("--b", -1e9, 1e9, True),
    "epsilon": ("--epsilon", 0.0, 10.0, False),
    "band_hz": ("--band-hz", 0.0, 1e5, False),
    "clock_offset": ("--clock-offset", -1e10, 1e10, True),
    "drift_ppm": ("--drift-ppm", -1e5, 1e5, True),
    "duration": ("--duration", 0.0, 86400.0, False),
    "interval": ("--interval", -1e7, 1e7, True),
    "mass_kg": ("--mass-kg", 0.0, 1000.0, False),
    "instance": ("--instance", 0, 1000, True),
}


def check_options(args) -> None:
    """Every numeric option finite and in its range (:data:`OPTION_RANGES`); a Q-filter
    ``--a`` a stable denominator.

    Raises
    ------
    InputError
        ``--tau -0.001: must be > 0 and <= 60``.
    """
    import math

    from hexaid.errors import InputError

    def flat(v):
        if isinstance(v, (list, tuple)):
            for x in v:
                yield from flat(x)
        else:
            yield v

    for attr, (option, lo, hi, lo_in) in OPTION_RANGES.items():
        value = getattr(args, attr, None)
        if value is None or isinstance(value, str):
            continue
        for v in flat(value):
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                continue
            ok = math.isfinite(v) and (v >= lo if lo_in else v > lo) and v <= hi
            if not ok:
                rng = f"{'>=' if lo_in else '>'} {lo:g} and <= {hi:g}"
                raise InputError(f"{option} {v:g}: must be finite, {rng}")
    if getattr(args, "td_ci95", None) and args.td_ci95[0] > args.td_ci95[1]:
        raise InputError(f"--td-ci95 {args.td_ci95[0]:g} {args.td_ci95[1]:g}: LO must not "
                         "exceed HI")
    if getattr(args, "a", None):
        from hexaid.io.vehicle_check import stable_q_denominator

        if not stable_q_denominator(list(args.a)):
            raise InputError(f"--a {' '.join(f'{x:g}' for x in args.a)}: not stable as a Q-filter "
                             "denominator (a0 > 0, every root in the left half-plane; e.g. 1 2)")
