"""Find the flights of a batch: flight folders and logs under a folder, or matching a glob."""

from __future__ import annotations

import glob
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

from hexaid.errors import InputError
from hexaid.io.folder import LOG_SUFFIXES

__all__ = ["FlightSpec", "discover_flights", "has_glob"]

_GLOB_CHARS = re.compile(r"[*?\[]")


@dataclass(frozen=True)
class FlightSpec:
    """One flight of a batch: its log and the files beside it.

    Attributes
    ----------
    id : str
        A short unique name (the flight folder or log relative to the batch root).
    log : Path
        The log file, absolute (or, for a matched path that is no log, that path: its row
        will carry the read error).
    loadcell : Path or None
        ``loadcell.csv`` beside the log, when present.
    vehicle : Path or None
        ``vehicle.toml`` beside the log, when present.
    index : int
        Position in the batch (the order of the summary table before sorting).
    """

    id: str
    log: Path
    loadcell: Path | None
    vehicle: Path | None
    index: int = 0


def has_glob(target: str) -> bool:
    """True when ``target`` holds glob characters (``*``, ``?``, ``[``)."""
    return bool(_GLOB_CHARS.search(target))


def _hidden(path: Path, root: Path) -> bool:
    try:
        parts = path.relative_to(root).parts
    except ValueError:
        parts = path.parts
    return any(p.startswith(".") for p in parts)


def _logs_under(folder: Path, exclude: tuple[Path, ...]) -> list[Path]:
    """Log files under ``folder`` (recursive), skipping hidden and excluded folders."""
    found: list[Path] = []
    for dirpath, dirnames, filenames in os.walk(folder):
        here = Path(dirpath)
        dirnames[:] = sorted(d for d in dirnames if not d.startswith(".")
                             and not any(_same(here / d, e) for e in exclude))
        for name in sorted(filenames):
            if not name.startswith(".") and Path(name).suffix.lower() in LOG_SUFFIXES:
                found.append(here / name)
    return found


def _same(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return False


def _glob_root(pattern: str) -> Path:
    """The folder before the first glob character of ``pattern``."""
    parts = Path(pattern).parts
    keep: list[str] = []
    for p in parts:
        if has_glob(p):
            break
        keep.append(p)
    return Path(*keep) if keep else Path(".")


def _logs_in_folder(folder: Path) -> int:
    return sum(1 for f in folder.iterdir() if f.is_file() and f.suffix.lower() in LOG_SUFFIXES)


def _make_id(log: Path, root: Path, logs_in_folder: int) -> str:
    unit = log.parent if logs_in_folder == 1 else log
    try:
        rel = unit.resolve().relative_to(root.resolve())
    except ValueError:
        rel = Path(os.path.relpath(unit.resolve(), root.resolve()))
    text = rel.as_posix()
    if text in ("", "."):
        text = unit.resolve().name or unit.as_posix()
    return text


def discover_flights(target: str | Path, exclude: Iterable[str | Path] = ()) -> list[FlightSpec]:
    """The flights of ``target``: a folder (searched recursively) or a glob pattern.

    A folder yields every log file (``*.ulg``, ``*.tlog``, ``*.bin``, ``*.mcap``) under it;
    each log's flight is the log with the ``loadcell.csv`` and ``vehicle.toml`` beside it
    (DESIGN.md "Flight folder").  A glob yields every match: a matched folder is searched
    like ``target`` itself, a matched file is a flight whatever its name (a file that is no
    log becomes a row with its read error).  Hidden files and folders and the ``exclude``
    folders (e.g. the batch's own output) are skipped.

    Parameters
    ----------
    target : str or Path
        A folder, or a pattern such as ``"fleet/*/flight.ulg"`` (``**`` recurses).
    exclude : iterable of str or Path
        Folders not to search.

    Returns
    -------
    list of FlightSpec
        In path order, ``index`` counting from 0.

    Raises
    ------
    InputError
        ``target`` does not exist, or nothing matches / no log is found.
    """
    text = str(target)
    excl = tuple(Path(e) for e in exclude)
    if Path(text).is_dir():
        root = Path(text)
        logs = _logs_under(root, excl)
        if not logs:
            raise InputError(f"no flight logs ({', '.join('*' + s for s in LOG_SUFFIXES)}) "
                             "found under this folder", path=root)
    elif has_glob(text):
        root = _glob_root(text)
        logs = []
        for m in sorted(glob.glob(text, recursive=True)):
            p = Path(m)
            if p.is_dir():
                if not any(_same(p, e) for e in excl):
                    logs += _logs_under(p, excl)
            elif p.is_file() and not _hidden(p, root):
                logs.append(p)
        if not logs:
            raise InputError(f"no flight logs match '{text}'")
    elif Path(text).is_file():
        root = Path(text).parent
        logs = [Path(text)]
    else:
        raise InputError("no such file or folder (and not a glob pattern)", path=text)

    unique: list[Path] = []
    seen: set[Path] = set()
    for p in logs:
        r = p.resolve()
        if r not in seen:
            seen.add(r)
            unique.append(p)
    specs: list[FlightSpec] = []
    used: set[str] = set()
    for i, log in enumerate(unique):
        # a folder holding one log is named by the folder, else the flight is the log itself
        n = _logs_in_folder(log.parent) if log.suffix.lower() in LOG_SUFFIXES else 0
        fid = _make_id(log, root, n)
        base, k = fid, 2
        while fid in used:
            fid = f"{base}#{k}"
            k += 1
        used.add(fid)
        log = log.absolute()     # workers (a Dask cluster) may run in another folder
        lc, vh = log.parent / "loadcell.csv", log.parent / "vehicle.toml"
        specs.append(FlightSpec(id=fid, log=log, loadcell=lc if lc.is_file() else None,
                                vehicle=vh if vh.is_file() else None, index=i))
    return specs
