"""Physically impossible sample values: dropped with a warning, never fitted.

A flipped bit in a float's exponent turns a thrust setpoint of 0.6 into 1.6e38, or an
accelerometer sample of 9.8 m/s² into 3e31.  Such a sample is not a measurement: no IMU
reads beyond its range (16-32 g for the accelerometers, 2000-4000 °/s for the gyros
PX4 and ArduPilot run), and a normalised command lies in [-1, 1].  Left in, one of them
dominates every least-squares fit downstream (a cost of 1e62; the fit then spends its
whole evaluation budget on nothing) and every statistic of the flight.

:func:`drop_value_outliers` drops, per channel, the samples with any component beyond
the channel's limit in :data:`LIMITS`, with a warning per channel that gives the count,
the first time and the largest magnitude.  The limits are far beyond any real vehicle's
range (a factor of 3 or more over the sensors' full scale), so a real flight never
loses a sample to them; they only catch values no sensor or controller could produce.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hexaid.errors import notice

__all__ = ["LIMITS", "drop_value_outliers", "value_limit"]

#: channel -> largest plausible magnitude of any component, in the channel's SI unit.
#: accelerations [m/s²]: 100 g, over 3x the widest IMU range (32 g); rates [rad/s]: 100,
#: over 1.4x the widest gyro range (4000 °/s = 70 rad/s); positions [m]: 10 000 km;
#: velocities [m/s]: 1000; quaternion components: 1.5 (unit quaternions hold |q_i| <= 1).
LIMITS: dict[str, float] = {
    "accel": 1000.0,
    "gyro": 100.0,
    "rates_sp": 100.0,
    "attitude": 1.5,
    "attitude_sp": 1.5,
    "accel_sp": 1000.0,
    "position": 1e7,
    "velocity": 1000.0,
    "position_sp": 1e7,
    "velocity_sp": 1000.0,
    "dob_d_hat": 1000.0,
    "accel_sp_dob": 1000.0,
}
#: thrust-like channels by unit: normalised commands lie in [-1, 1] (10 leaves room for
#: any scaling an autopilot uses short of percent); in newtons, 1e5 N is ten tonnes.
THRUST_CHANNELS = ("thrust_sp", "thrust_cmd", "hover_thrust")
THRUST_LIMITS = {"N": 1e5, "": 10.0, "normalized": 10.0}


def value_limit(name: str, units: str) -> float | None:
    """The largest plausible magnitude of channel ``name`` in ``units``, or None (no limit)."""
    if name in THRUST_CHANNELS:
        return THRUST_LIMITS.get(units, THRUST_LIMITS["normalized"])
    return LIMITS.get(name)


def drop_value_outliers(flight):
    """``flight`` without the channel samples whose values no vehicle can produce.

    Parameters
    ----------
    flight : Flight

    Returns
    -------
    Flight
        ``flight`` itself when every sample is within its channel's :func:`value_limit`,
        else a copy with the offending samples (whole rows) dropped and a warning for each
        channel that lost any.
    """
    channels = dict(flight.channels)
    warnings = list(flight.warnings)
    for name, ch in flight.channels.items():
        limit = value_limit(name, ch.units)
        if limit is None or not len(ch):
            continue
        v = ch.values
        # one pass over the whole array first: the extremes within the limit (a NaN
        # anywhere makes them NaN) leave every sample in
        if -limit <= np.min(v) and np.max(v) <= limit:
            continue
        mag = np.abs(v) if v.ndim == 1 else np.max(np.abs(v), axis=1)
        bad = ~(mag <= limit)   # NaN is bad too
        n_bad = int(np.count_nonzero(bad))
        if not n_bad:
            continue
        first = float(ch.t_s[bad][0])
        finite = mag[bad][np.isfinite(mag[bad])]
        worst = f"up to {float(finite.max()):.3g}" if finite.size else "non-finite"
        unit = ch.units or "normalized"
        warnings.append(
            notice("implausible-values",
                   f"{name}: dropped {n_bad} samples with physically impossible values ({worst}; "
                   f"the limit is {limit:g} {unit}; first at t={first:.2f} s; corrupt records?)"))
        keep = ~bad
        channels[name] = dataclasses.replace(ch, t_s=ch.t_s[keep], values=ch.values[keep])
    if len(warnings) == len(flight.warnings):
        return flight
    return dataclasses.replace(flight, channels=channels, warnings=warnings)
