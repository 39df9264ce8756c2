"""Complete a vehicle description for replay: identify what the vehicle file lacks."""

from __future__ import annotations

from hexaid.io.flight import Flight
from hexaid.io.vehicle import Vehicle

__all__ = ["missing_for_replay", "complete_vehicle"]


def missing_for_replay(flight: Flight, vehicle: Vehicle, mode: str = "dob") -> list[str]:
    """Vehicle-file values a replay in ``mode`` needs and the file does not give."""
    missing = [k for k, v in (("attitude.roll", vehicle.roll), ("attitude.pitch", vehicle.pitch),
                              ("thrust.T_th", vehicle.T_th_s), ("thrust.zeta", vehicle.zeta))
               if v is None]
    if (vehicle.thrust_scale_n is None and flight.has("thrust_sp")
            and flight.channel("thrust_sp").units != "N"):
        missing.append("thrust.scale_N")
    if mode == "force" and "thrust" not in vehicle.delays_s:
        missing.append("delays.thrust")
    return missing


def complete_vehicle(flight: Flight, vehicle: Vehicle, mode: str = "dob"
                     ) -> tuple[Vehicle, list[str], object | None]:
    """Fill the values :func:`missing_for_replay` lists by identification on ``flight``.

    Returns ``(vehicle, notes, identification)``; ``identification`` is None when nothing
    was missing.  Values the vehicle file gives are kept.
    """
    missing = missing_for_replay(flight, vehicle, mode)
    if not missing:
        return vehicle, [], None
    from hexaid.ident import identify

    ident = identify(flight, vehicle)
    full = ident.to_vehicle(vehicle)
    notes = [f"identified from this log (not in the vehicle file): {', '.join(missing)}"]
    return full, notes, ident
