"""``read_flight``: one entry point for every log format."""

from __future__ import annotations

from pathlib import Path

from hexaid.errors import InputError, LogFormatError
from hexaid.io.flight import Flight

__all__ = ["read_flight", "sniff_format"]

ULOG_MAGIC = b"ULog\x01\x12\x35"
MCAP_MAGIC = b"\x89MCAP0\r\n"


def sniff_format(path: str | Path) -> str:
    """``"ulog"``, ``"mcap"``, ``"tlog"`` or ``"bin"`` from the magic bytes and extension."""
    from hexaid.io.paths import check_input_file, check_not_mostly_zeros

    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, not a log file", path=path)
    check_input_file(path, "log")
    check_not_mostly_zeros(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(16)
    except FileNotFoundError:
        raise InputError("no such file", path=path) from None
    except IsADirectoryError:
        raise InputError("is a folder, not a log file", path=path) from None
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    ext = path.suffix.lower()
    if ext == ".tlog":
        return "tlog"
    if ext == ".bin":
        return "bin"
    if ext == ".ulg":
        raise LogFormatError("not a ULog file (bad magic bytes)", path=path)
    if ext == ".mcap":
        raise LogFormatError("not an MCAP file (bad magic bytes)", path=path)
    raise LogFormatError(
        f"unknown log format (extension '{ext}'; expected .ulg, .tlog, .bin or .mcap)", path=path
    )


def read_flight(path: str | Path, **options) -> Flight:
    """Read a flight log into a :class:`Flight`.

    Parameters
    ----------
    path : str or Path
        A ``.ulg``, ``.tlog``, ``.bin`` or ``.mcap`` file (a flight folder is resolved by
        :func:`hexaid.io.resolve_flight` first).
    **options
        Passed to the format's importer (e.g. ``instance=0`` for ULog multi-instance
        topics, ``system=1`` for MAVLink).

    Raises
    ------
    LogFormatError
        The file is not a readable log of its format.
    """
    path = Path(path)
    if path.is_dir():
        from hexaid.io.folder import resolve_flight

        path = resolve_flight(path).log
    from hexaid.io.timecheck import drop_time_outliers
    from hexaid.io.valuecheck import drop_value_outliers

    return drop_value_outliers(drop_time_outliers(_read(path, sniff_format(path), options)))


def _read(path: Path, fmt: str, options: dict) -> Flight:
    if fmt == "ulog":
        from hexaid.io.ulog import read_ulog

        return read_ulog(path, **options)
    from hexaid.progress import working

    if fmt == "mcap":
        from hexaid.io.mcap_log import read_mcap

        with working("hexaid") as w:       # no byte counter here: an elapsed-time line
            w.set_stage(f"reading {path.name}")
            return read_mcap(path, **options)
    from hexaid.io.mavlink import read_mavlink

    if fmt == "bin":
        with working("hexaid") as w:
            w.set_stage(f"reading {path.name}")
            return read_mavlink(path, **options)
    return read_mavlink(path, **options)           # a tlog draws its own bar
