"""Importers into one in-memory flight model (NED/FRD, SI, seconds).

``read_flight(path)`` dispatches on the file's contents/extension to the ULog, MAVLink
(tlog / DataFlash bin) or MCAP importer; ``read_loadcell(path)`` reads a load-cell CSV;
``Vehicle.load(path)`` reads a vehicle file; ``resolve_flight(path)`` finds the log,
``loadcell.csv`` and ``vehicle.toml`` of a flight folder.
"""

from hexaid.io.flight import CHANNELS, Channel, Flight, TopicInfo
from hexaid.io.folder import FlightPaths, resolve_flight
from hexaid.io.read import read_flight
from hexaid.io.vehicle import Vehicle

__all__ = [
    "CHANNELS",
    "Channel",
    "Flight",
    "TopicInfo",
    "FlightPaths",
    "resolve_flight",
    "read_flight",
    "read_loadcell",
    "LoadCell",
    "Vehicle",
]


def __getattr__(name):  # lazy: the load-cell reader pulls in pandas
    if name in ("read_loadcell", "LoadCell"):
        from hexaid.io import loadcell

        return getattr(loadcell, name)
    raise AttributeError(name)
