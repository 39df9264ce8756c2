"""Is a log sampled fast enough for delay identification?  One small pure check.

The delays hexaid identifies (T_p, T_n, T_d of section V.B) are of the order of 10 ms;
a signal logged below :data:`MIN_RATE_HZ` cannot resolve them.  :func:`rate_warnings`
names the slow channels and says how to log faster for the log's format (for PX4 the
``SDLOG_PROFILE`` bits *System identification* (bit 3, +8) and *High rate* (bit 4, +16)).
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from hexaid.errors import notice
from hexaid.io.flight import Flight

__all__ = ["MIN_RATE_HZ", "RATE_CHANNELS", "SDLOG_SYSID_BIT", "SDLOG_HIGH_RATE_BIT",
           "rate_warnings", "faster_logging_hint", "grid_rate_hz", "held_index", "HOLD_TOLERANCE"]

#: a setpoint sample up to this fraction of a grid period after a grid instant is held
#: from that instant on (timestamps of samples taken at the grid instants carry rounding)
HOLD_TOLERANCE = 1e-3

#: slowest rate [Hz] that resolves ~10 ms delays
MIN_RATE_HZ = 100.0
#: the channels whose rate limits the delay identification
RATE_CHANNELS = ("attitude", "attitude_sp", "thrust_sp", "accel")
#: PX4 SDLOG_PROFILE bit: "System identification" (high rate actuator control and IMU data)
SDLOG_SYSID_BIT = 3
#: PX4 SDLOG_PROFILE bit: "High rate" (full rates of attitude, rates and actuators)
SDLOG_HIGH_RATE_BIT = 4


def grid_rate_hz(rate_hz: float) -> float:
    """The rate of a uniform resampling grid for a channel logged at ``rate_hz`` [Hz].

    A median sample rate estimated from microsecond timestamps carries rounding (a 250 Hz
    log gives 250.000000006 Hz); a grid built on it drifts away from the sample instants
    (by 20 ns after 15 minutes), and a zero-order hold of a setpoint on it then takes the
    sample before instead of the one at the instant: a whole sample of false delay in the
    later part of a long log.  A rate within 1e-6 of a whole number of hertz (every PX4
    and ArduPilot logging rate) is therefore taken as that number; any other is used as
    it is.
    """
    r = float(rate_hz)
    n = round(r)
    return float(n) if n > 0 and abs(r - n) <= 1e-6 * r else r


def held_index(sample_t_s: np.ndarray, t_s: np.ndarray, tolerance_s: float) -> np.ndarray:
    """Zero-order hold: the index of the last sample at or before each of ``t_s`` [s] (a
    sample up to ``tolerance_s`` after it counts as at it), the first before the first.

    ``sample_t_s`` is sorted (a :class:`~hexaid.io.flight.Channel`'s times are strictly
    increasing).  A channel sampled on the grid ``t_s`` itself (a setpoint logged at the
    grid's rate: every setpoint of the benchmark flights) holds sample ``k0 + i`` at
    ``t_s[i]``: that is checked elementwise (:func:`_on_grid_index`, about a fifth of
    the binary searches' cost on an hour's 900 000 samples) and the searches are made
    only when it does not hold; the same indices either way."""
    x = np.asarray(t_s) + tolerance_s
    k0 = _on_grid_index(sample_t_s, x)
    if k0 is not None:
        return np.arange(k0, k0 + x.size)
    idx = np.searchsorted(sample_t_s, x, side="right") - 1
    return np.clip(idx, 0, len(sample_t_s) - 1)


def _on_grid_index(sample_t_s: np.ndarray, x: np.ndarray) -> int | None:
    """``k0`` when the last sample at or before each ``x[i]`` is ``k0 + i`` (the sorted
    ``sample_t_s`` has one sample in each ``(x[i-1], x[i]]`` and none between the last
    one and ``x[-1]``), which ``searchsorted(sample_t_s, x, "right") - 1`` then gives;
    None otherwise (also when an ``x`` lies before the first sample, which the hold
    clips to it).  The comparisons are searchsorted's: ``k0 + i`` is the count of
    samples ``<= x[i]``, less one, exactly when ``sample_t_s[k0 + i] <= x[i] <
    sample_t_s[k0 + i + 1]``."""
    ts = np.asarray(sample_t_s)
    n, m = x.size, ts.size
    if n < 2 or x.ndim != 1 or ts.ndim != 1 or ts.dtype != x.dtype:
        return None
    k0 = int(np.searchsorted(ts, x[0], side="right")) - 1
    if k0 < 0 or k0 + n > m:
        return None
    if not np.all(ts[k0:k0 + n] <= x):
        return None
    after = ts[k0 + 1:k0 + n + 1]       # the next samples (none after the last one)
    if not np.all(after > x[:after.size]):
        return None
    return k0


def faster_logging_hint(fmt: str, params: dict | None = None) -> str:
    """How to log faster, for a log of format ``fmt`` (``ulog``, ``tlog``, ``bin``, ``mcap``)."""
    if fmt == "ulog":
        want = (1 << SDLOG_SYSID_BIT) | (1 << SDLOG_HIGH_RATE_BIT)
        hint = (f"log with PX4 SDLOG_PROFILE bit {SDLOG_SYSID_BIT} (system identification, "
                f"+{1 << SDLOG_SYSID_BIT}) and bit {SDLOG_HIGH_RATE_BIT} (high rate, "
                f"+{1 << SDLOG_HIGH_RATE_BIT}) set")
        profile = (params or {}).get("SDLOG_PROFILE")
        if profile is not None:
            profile = int(profile)
            hint += f"; this log has SDLOG_PROFILE={profile}, use {profile | want}"
        return hint
    if fmt == "tlog":
        return ("telemetry streams are too slow: use the on-board log (PX4 .ulg with "
                "SDLOG_PROFILE bits 3 and 4, ArduPilot .bin) or raise the stream rates")
    if fmt == "bin":
        return "raise the ArduPilot logging rate (e.g. LOG_BITMASK with fast attitude / IMU)"
    if fmt == "mcap":
        return "raise the publication rate of the bridged topics (uXRCE-DDS topic rates)"
    return "log these signals at 100 Hz or more"


def rate_warnings(flight: Flight, min_rate_hz: float = MIN_RATE_HZ,
                  channels: Iterable[str] = RATE_CHANNELS) -> list[str]:
    """Warnings for channels logged too slowly to resolve ~10 ms delays.

    Parameters
    ----------
    flight : Flight
    min_rate_hz : float [Hz]
        Slowest acceptable median sample rate (0.1 % below it still passes).
    channels : iterable of str
        Channels to check (those absent from the flight are skipped).

    Returns
    -------
    list of str
        Empty when every present channel is fast enough, else one line naming the slow
        channels with their rates [Hz] and the way to log faster.
    """
    slow = [(n, flight.channels[n].rate_hz) for n in channels
            if n in flight.channels and len(flight.channels[n]) >= 2
            and flight.channels[n].rate_hz < min_rate_hz * (1 - 1e-3)]  # 100 Hz +- jitter ok
    if not slow:
        return []
    names = ", ".join(f"{n} {r:.1f} Hz" for n, r in slow)
    return [notice("rate-too-low", f"logged below {min_rate_hz:g} Hz: {names}; too slow to "
                   "resolve the ~10 ms delays hexaid identifies: "
                   f"{faster_logging_hint(flight.format, flight.params)}")]
