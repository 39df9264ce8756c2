"""MAVLink telemetry logs (``.tlog``) and ArduPilot DataFlash logs (``.bin``) -> :class:`Flight`.

:func:`read_mavlink` reads either: :mod:`hexaid.io.tlog` (with its fast path
:mod:`hexaid.io.tlog_scan` and its clocks :mod:`hexaid.io.tlog_clock`) or
:mod:`hexaid.io.dataflash`, both through pymavlink's connection (:mod:`hexaid.io.mavconn`)
where they need it.  Each module's docstring lists its channel sources.
"""

from __future__ import annotations

from pathlib import Path

from hexaid.errors import InputError
from hexaid.io.flight import Flight

__all__ = ["read_mavlink"]


def read_mavlink(path: str | Path, system: int | None = None,
                 component: int | None = None) -> Flight:
    """Read a MAVLink ``.tlog`` or an ArduPilot DataFlash ``.bin`` into a :class:`Flight`.

    Parameters
    ----------
    path : str or Path
        The log file; ``.bin`` is read as DataFlash, anything else as a tlog.
    system : int, optional
        MAVLink system id whose messages make the channels (tlog only).  Default: the
        autopilot (module docstring).
    component : int, optional
        MAVLink component id within ``system`` (tlog only).  Default: the autopilot's
        component; a message type it does not send is taken from the system's other
        component that sends it most.

    Returns
    -------
    Flight
        ``format`` ``"tlog"`` or ``"bin"``; channels in SI units, NED/FRD, ``t_s`` [s]
        since the earliest boot time; ``topics`` counts every message type.

    Raises
    ------
    LogFormatError
        Not a readable log: no valid message at all, or pymavlink cannot open it.
    InputError
        ``system`` / ``component`` not present in the log.
    """
    path = Path(path)
    if path.suffix.lower() == ".bin":
        if system is not None or component is not None:
            raise InputError("system=/component= apply to tlogs only, not DataFlash .bin",
                             path=path)
        from hexaid.io.dataflash import read_dataflash

        return read_dataflash(path)
    from hexaid.io.tlog import read_tlog

    return read_tlog(path, system, component)

