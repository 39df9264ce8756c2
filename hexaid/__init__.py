"""hexaid: offline analysis of multirotor flight logs with the acceleration DOB method.

The signal flow is ``io -> ident -> dob -> analysis -> report``, with ``sim`` beside it
(see ``DESIGN.md`` in the shared folder and ``docs/method.md``).  The main entry points
are here, imported on first use (``import hexaid`` stays fast)::

    import hexaid
    flight = hexaid.read_flight("flight.ulg")
    vehicle = hexaid.Vehicle.load("vehicle.toml")
    ident = hexaid.identify(flight, vehicle)
    d_hat = hexaid.replay(flight, ident.to_vehicle(vehicle))
    taus = hexaid.tau_range(0.1)
    report = hexaid.build_report(flight, vehicle, hexaid.read_loadcell("loadcell.csv"))
"""

from typing import Any

from hexaid.errors import (
    DataQualityWarning,
    HexaidError,
    InputError,
    LogFormatError,
    MissingSignalError,
)

__version__ = "0.1.0"

#: public name -> the module that defines it (imported on first access)
_LAZY = {
    "read_flight": "hexaid.io",
    "read_loadcell": "hexaid.io.loadcell",
    "Vehicle": "hexaid.io",
    "identify": "hexaid.ident",
    "replay": "hexaid.dob",
    "nominal_models": "hexaid.dob",
    "tau_range": "hexaid.analysis",
    "build_report": "hexaid.report",
    "write_report": "hexaid.report",
}

__all__ = [
    "__version__",
    *_LAZY,
    "HexaidError",
    "LogFormatError",
    "MissingSignalError",
    "InputError",
    "DataQualityWarning",
]


def __getattr__(name: str) -> Any:
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'hexaid' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(mod), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
