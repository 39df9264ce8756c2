"""Vehicle profiles of the simulator: which inner loops the simulated vehicle flies.

- ``paper``: the paper's loops (eq. 14 angle PID -> torque, eq. 15 thrust PID through the
  rotor lag), delays 100 ms (attitude) and 60 ms (thrust) -- the default;
- ``px4``: PX4's multicopter cascade (:mod:`hexaid.sim.px4_loop`) with PX4's default
  gains, a control effectiveness of 113/108/14 rad/s² per unit torque, an open-loop
  thrust path (normalised thrust -> rotor lag 35 ms, ζ 0.8, 45 N at full thrust) and
  delays that are not multiples of the 1 ms physics step (attitude 43.7 ms, thrust
  28.1 ms).

- ``ardupilot``: ArduCopter 4.x's cascade (:mod:`hexaid.sim.ardu_loop`: ATC_INPUT_TC
  input shaping -> angle P + rate feed-forward -> AC_PID rate loop with FLTT/FLTE/FLTD and
  INS_GYRO_FILTER) with ArduCopter's default gains, a control effectiveness of 130/125/12
  rad/s² per unit torque, the motors' 2 Hz throttle filter, an open-loop thrust path
  (throttle out -> rotor lag 35 ms, ζ 0.8, 45 N at full throttle), a 400 Hz loop and
  delays off the 1/1200 s physics grid (attitude 21.7 ms, thrust 27.3 ms); written as a
  DataFlash ``.bin`` (``--format bin``).

- ``realistic``: the ``px4`` vehicle with every realism factor of
  :mod:`hexaid.sim.realism` on: six motors (T_m 40 ms, 3 % spread, thrust k ω²,
  saturation) through PX4's mixer, vibration at 108 Hz (accelerometer 2 m/s², gyro
  0.05 rad/s), an attitude estimate with a 4 ms lag and a 0.3° slowly varying error,
  wind 3 m/s north with 1 m/s gusts and quadratic drag, a 10 % battery sag and a
  take-off from 0.2 m in ground effect.

A profile is a function returning the :class:`~hexaid.sim.core.SimVehicle`;
:func:`with_factors` switches single realism factors on for a profile's vehicle.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from hexaid.sim.ardu_loop import ArduParams
from hexaid.sim.core import SimVehicle
from hexaid.sim.px4_loop import Px4Params
from hexaid.sim.realism import Realism

__all__ = ["PROFILES", "REALISTIC", "FACTORS", "paper", "px4", "ardupilot", "realistic",
           "with_factors", "profile_vehicle", "PROFILE_RATES_HZ"]


def paper() -> SimVehicle:
    """The paper's hexarotor (eq. 14/15 loops)."""
    return SimVehicle()


def px4() -> SimVehicle:
    """A hexarotor flying PX4's attitude -> rate cascade with PX4's default gains."""
    return SimVehicle(name="sim-hexa-px4", px4=Px4Params(), T_th_s=0.035, zeta=0.8,
                      T_d_attitude_s=0.0437, T_d_thrust_s=0.0281)


def ardupilot() -> SimVehicle:
    """A hexarotor flying ArduCopter's attitude cascade with ArduCopter's default gains."""
    return SimVehicle(name="sim-hexa-ardupilot", ardupilot=ArduParams(), T_th_s=0.035, zeta=0.8,
                      T_d_attitude_s=0.0217, T_d_thrust_s=0.0273)


#: profile -> (control, physics) rates [Hz] the scenarios use unless told (ArduCopter's
#: 400 Hz loop; the others the simulator's defaults)
PROFILE_RATES_HZ: dict[str, tuple[float, float]] = {"ardupilot": (400.0, 1200.0)}


#: every realism factor on, at the sizes of the ``realistic`` profile
REALISTIC = Realism(motors="hexa", motor_T_s=0.04, motor_spread=0.03,
                    vibration_accel_mps2=2.0, vibration_gyro_radps=0.05, vibration_hz=108.0,
                    ekf_lag_s=0.004, ekf_error_rad=0.005, wind_mps=(3.0, 0.0, 0.0), gust_mps=1.0,
                    battery_sag=0.10, ground_effect=True)

#: factor name -> the fields of :data:`REALISTIC` that switch it on alone
FACTORS: dict[str, dict] = {
    "motors": {"motors": "hexa", "motor_T_s": 0.04, "motor_spread": 0.03},
    "motors_quad": {"motors": "quad", "motor_T_s": 0.04, "motor_spread": 0.03},
    "vibration": {"vibration_accel_mps2": 2.0, "vibration_gyro_radps": 0.05},
    "ekf": {"ekf_lag_s": 0.004, "ekf_error_rad": 0.005},
    "wind": {"wind_mps": (3.0, 0.0, 0.0), "gust_mps": 1.0},
    "battery_sag": {"battery_sag": 0.10},
    "ground_effect": {"ground_effect": True},
}


def with_factors(*names: str, base: SimVehicle | None = None) -> SimVehicle:
    """The ``px4`` vehicle (or ``base``) with the named realism factors of :data:`FACTORS`
    switched on (the even-delays factor is the profile's own: 43.7/28.1 ms)."""
    fields: dict = {}
    for name in names:
        fields.update(FACTORS[name])
    v = base or px4()
    return dataclasses.replace(v, realism=Realism(**fields), name=v.name + "+" + "+".join(names))


def realistic() -> SimVehicle:
    """The ``px4`` vehicle with every realism factor on (module docstring)."""
    return dataclasses.replace(px4(), name="sim-hexa-realistic", realism=REALISTIC)


#: profile name -> function returning its SimVehicle
PROFILES: dict[str, Callable[[], SimVehicle]] = {"paper": paper, "px4": px4,
                                                 "ardupilot": ardupilot, "realistic": realistic}


def profile_vehicle(name: str) -> SimVehicle:
    """The vehicle of profile ``name`` (InputError naming the choices when unknown)."""
    if name not in PROFILES:
        from hexaid.errors import InputError

        raise InputError(f"unknown vehicle profile '{name}' (choose from {', '.join(PROFILES)})")
    return PROFILES[name]()
