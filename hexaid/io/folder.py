"""Flight folders (DESIGN.md): one log plus optional ``loadcell.csv`` and ``vehicle.toml``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hexaid.errors import InputError

__all__ = ["LOG_SUFFIXES", "FlightPaths", "resolve_flight"]

LOG_SUFFIXES = (".ulg", ".tlog", ".mcap", ".bin")


@dataclass(frozen=True)
class FlightPaths:
    """The files of one flight: the log and, when present, load cell and vehicle file."""

    log: Path
    loadcell: Path | None = None
    vehicle: Path | None = None


def resolve_flight(
    path: str | Path, loadcell: str | Path | None = None, vehicle: str | Path | None = None
) -> FlightPaths:
    """Resolve a LOG argument: a log file, or a folder holding exactly one log.

    Explicit ``loadcell`` / ``vehicle`` paths override what the folder holds; for a bare
    log file, ``loadcell.csv`` and ``vehicle.toml`` beside it are used when present.
    """
    p = Path(path)
    if not p.exists():
        raise InputError("no such file or folder", path=p)
    if p.is_dir():
        logs = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in LOG_SUFFIXES)
        if not logs:
            raise InputError(
                f"folder holds no flight log ({', '.join('*' + s for s in LOG_SUFFIXES)})", path=p
            )
        if len(logs) > 1:
            names = ", ".join(f.name for f in logs)
            raise InputError(f"folder holds several logs ({names}); name one", path=p)
        log, folder = logs[0], p
    else:
        log, folder = p, p.parent
    lc = Path(loadcell) if loadcell else (folder / "loadcell.csv")
    vh = Path(vehicle) if vehicle else (folder / "vehicle.toml")
    if loadcell and not lc.exists():
        raise InputError("load-cell file not found", path=lc)
    if vehicle and not vh.exists():
        raise InputError("vehicle file not found", path=vh)
    return FlightPaths(log=log, loadcell=lc if lc.exists() else None,
                       vehicle=vh if vh.exists() else None)
