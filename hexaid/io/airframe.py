"""Which kind of vehicle flew a log, and refusing what hexaid cannot analyse.

The identification, the replay, the tau analysis and the report model a multirotor (the
paper's loop, eq. 2 and 14-15).  A fixed-wing aircraft or a rover log is refused with a
one-line error naming the MAVLink vehicle type; ``hexaid info`` still lists it.  VTOL
types are accepted (they hover as multirotors).

The type comes from the MAVLink HEARTBEAT of the chosen system (tlog), the PX4 parameter
``MAV_TYPE`` (ULog, or PARAM_VALUE in a tlog), or the ArduPilot firmware name in the log's
messages (DataFlash: ArduPlane, ArduRover / Rover, ArduSub).
"""

from __future__ import annotations

from hexaid.errors import InputError

__all__ = ["MULTIROTOR_TYPES", "NOT_MULTIROTOR", "mav_type", "require_multirotor"]

#: MAV_TYPE values of vehicles that hover on rotors (incl. helicopter and VTOL types)
MULTIROTOR_TYPES = {2: "quadrotor", 3: "coaxial", 4: "helicopter", 13: "hexarotor",
                    14: "octorotor", 15: "tricopter", 19: "VTOL tailsitter (duo)",
                    20: "VTOL tailsitter (quad)", 21: "VTOL tiltrotor", 22: "VTOL standard",
                    23: "VTOL reserved", 24: "VTOL reserved", 25: "VTOL reserved",
                    29: "dodecarotor", 35: "decarotor"}
#: MAV_TYPE values of vehicles hexaid refuses
NOT_MULTIROTOR = {1: "fixed wing", 7: "airship", 8: "free balloon", 9: "rocket",
                  10: "ground rover", 11: "surface boat", 12: "submarine",
                  16: "flapping wing", 17: "kite", 28: "parafoil", 32: "fixed wing (VTOL off)",
                  34: "wind-powered glider"}
_ARDUPILOT = {"ArduPlane": 1, "ArduRover": 10, "Rover": 10, "ArduSub": 12,
              "Blimp": 7}


def mav_type(flight) -> int | None:
    """The MAVLink vehicle type of ``flight`` (a :class:`~hexaid.io.Flight`), or None."""
    info, params = getattr(flight, "info", None) or {}, getattr(flight, "params", None) or {}
    t = info.get("mav_type")
    if t is not None:
        try:
            return int(t)
        except (TypeError, ValueError):
            pass
    p = params.get("MAV_TYPE")
    if p is not None:
        try:
            return int(p)
        except (TypeError, ValueError, OverflowError):
            pass
    ver = str(info.get("ver_sw") or "")
    for name, typ in _ARDUPILOT.items():
        if ver.startswith(name):
            return typ
    return None


def require_multirotor(flight):
    """``flight`` itself; :class:`InputError` when it comes from a vehicle that is no
    multirotor.

    Raises
    ------
    InputError
        ``flight.tlog: not a multirotor (MAV_TYPE 1: fixed wing): hexaid analyses
        multirotor flights; hexaid info still lists the log``.
    """
    t = mav_type(flight)
    if t in NOT_MULTIROTOR:
        raise InputError(f"not a multirotor (MAV_TYPE {t}: {NOT_MULTIROTOR[t]}): hexaid "
                         "identifies and replays multirotor flights only ('hexaid info' still "
                         "lists this log)", path=getattr(flight, "path", None))
    return flight
