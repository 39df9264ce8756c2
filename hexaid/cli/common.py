"""Helpers shared by the CLI commands: JSON output, flight/vehicle loading, progress."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_json_option", "add_vehicle_option", "emit_json", "load_vehicle", "is_quiet",
           "add_mass_option", "vehicle_or_default"]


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
