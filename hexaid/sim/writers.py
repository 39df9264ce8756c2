"""One entry point for the log writers: :func:`write_log` (ULog, tlog, MCAP, DataFlash)."""

from __future__ import annotations

import importlib
from pathlib import Path

from hexaid.errors import InputError
from hexaid.sim.px4_topics import TopicLog

__all__ = ["LOG_EXTENSIONS", "write_log"]

#: log format -> conventional file extension
LOG_EXTENSIONS: dict[str, str] = {"ulog": ".ulg", "tlog": ".tlog", "mcap": ".mcap", "bin": ".bin"}

#: format -> writer function in ``hexaid.sim.write_<fmt>`` (imported when used: the tlog and
#: MCAP writers import pymavlink and mcap)
_WRITERS = {"ulog": "write_ulog", "tlog": "write_tlog", "mcap": "write_mcap",
            "bin": "write_dataflash"}


def write_log(topic_log: TopicLog, path: str | Path, fmt: str) -> Path:
    """Write a simulated log in one of the flight-log formats, atomically.

    Parameters
    ----------
    topic_log : TopicLog or DataFlashLog
        The log (topics with ``timestamp`` [µs since boot], schemas, params, info); for
        ``bin`` an ArduPilot :class:`~hexaid.sim.write_dataflash.DataFlashLog`.
    path : str or Path
        Output file, used as given (see :data:`LOG_EXTENSIONS` for the usual suffix).
    fmt : {"ulog", "tlog", "mcap", "bin"}
        PX4 ULog (:func:`~hexaid.sim.write_ulog.write_ulog`), MAVLink 2 telemetry log
        (:func:`~hexaid.sim.write_tlog.write_tlog`), ROS 2 MCAP
        (:func:`~hexaid.sim.write_mcap.write_mcap`) or ArduPilot DataFlash
        (:func:`~hexaid.sim.write_dataflash.write_dataflash`).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InputError
        An unknown ``fmt``, or what the chosen writer raises.
    """
    if fmt not in _WRITERS:
        raise InputError(f"log format fmt={fmt!r} is not one of {sorted(_WRITERS)}")
    if (fmt == "bin") == isinstance(topic_log, TopicLog):
        raise InputError(f"log format fmt={fmt!r} takes a "
                         f"{'DataFlashLog' if fmt == 'bin' else 'TopicLog'}, not a "
                         f"{type(topic_log).__name__}")
    writer = getattr(importlib.import_module(f"hexaid.sim.{_WRITERS[fmt]}"), _WRITERS[fmt])
    return writer(topic_log, path)
