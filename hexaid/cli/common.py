"""Helpers shared by the CLI commands: JSON output, flight/vehicle loading, progress."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["add_json_option", "add_vehicle_option", "emit_json", "to_jsonable", "load_vehicle"]


def add_json_option(p) -> None:
    p.add_argument("--json", metavar="PATH|-", default=None,
                   help="write the machine-readable result as JSON to PATH, or '-' for stdout")


def add_vehicle_option(p) -> None:
    p.add_argument("--vehicle", metavar="FILE", default=None,
                   help="vehicle file (TOML); default vehicle.toml in the flight folder")


def to_jsonable(obj: Any) -> Any:
    """Numbers, arrays and dataclass-like dicts as plain JSON (NaN/inf -> null)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def emit_json(result: Any, dest: str | None) -> None:
    """Write ``result`` as JSON to ``dest`` ('-' = stdout), atomically for a file."""
    if dest is None:
        return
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
