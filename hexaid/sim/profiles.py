"""Vehicle profiles of the simulator: which inner loops the simulated vehicle flies.

- ``paper``: the paper's loops (eq. 14 angle PID -> torque, eq. 15 thrust PID through the
  rotor lag), delays 100 ms (attitude) and 60 ms (thrust) -- the default;
- ``px4``: PX4's multicopter cascade (:mod:`hexaid.sim.px4_loop`) with PX4's default
  gains, a control effectiveness of 113/108/14 rad/s² per unit torque, an open-loop
  thrust path (normalised thrust -> rotor lag 35 ms, ζ 0.8, 45 N at full thrust) and
  delays that are not multiples of the 1 ms physics step (attitude 43.7 ms, thrust
  28.1 ms).

A profile is a function returning the :class:`~hexaid.sim.core.SimVehicle`.
"""

from __future__ import annotations

from typing import Callable

from hexaid.sim.core import SimVehicle
from hexaid.sim.px4_loop import Px4Params

__all__ = ["PROFILES", "paper", "px4", "profile_vehicle"]


def paper() -> SimVehicle:
    """The paper's hexarotor (eq. 14/15 loops)."""
    return SimVehicle()


def px4() -> SimVehicle:
    """A hexarotor flying PX4's attitude -> rate cascade with PX4's default gains."""
    return SimVehicle(name="sim-hexa-px4", px4=Px4Params(), T_th_s=0.035, zeta=0.8,
                      T_d_attitude_s=0.0437, T_d_thrust_s=0.0281)


#: profile name -> function returning its SimVehicle
PROFILES: dict[str, Callable[[], SimVehicle]] = {"paper": paper, "px4": px4}


def profile_vehicle(name: str) -> SimVehicle:
    """The vehicle of profile ``name`` (InputError naming the choices when unknown)."""
    if name not in PROFILES:
        from hexaid.errors import InputError

        raise InputError(f"unknown vehicle profile '{name}' (choose from {', '.join(PROFILES)})")
    return PROFILES[name]()
