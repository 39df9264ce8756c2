"""The in-memory flight model: one :class:`Flight` per log, whatever its format.

Conventions (DESIGN.md): SI units, float64, time ``t_s`` in seconds since the log's start,
earth frame NED, body frame FRD, quaternions ``[w, x, y, z]`` body to earth.  Each channel
keeps its own time base; :meth:`Flight.resample` puts channels on a common grid explicitly.

Canonical channel names and their shapes (``N`` samples, time first):

==================  =========  =====================================================
name                shape      meaning [unit, frame]
==================  =========  =====================================================
``accel``           (N, 3)     IMU specific force [m/s², body FRD]
``gyro``            (N, 3)     body angular rate [rad/s, body FRD]
``attitude``        (N, 4)     attitude quaternion, body to NED [w, x, y, z]
``attitude_sp``     (N, 4)     attitude setpoint quaternion, body to NED
``thrust_sp``       (N,)       collective thrust setpoint, positive up (along -z body)
                               [normalised 0..1, or N when ``units == "N"``]
``thrust_cmd``      (N,)       thrust the rate controller sent to the mixer, positive up
                               [normalised] (``vehicle_thrust_setpoint``/``actuator_controls_0``)
``accel_sp``        (N, 3)     applied acceleration setpoint [m/s², NED]
``position``        (N, 3)     local position [m, NED]
``velocity``        (N, 3)     local velocity [m/s, NED]
``position_sp``     (N, 3)     local position setpoint [m, NED]
``velocity_sp``     (N, 3)     local velocity setpoint [m/s, NED]
``hover_thrust``    (N,)       hover thrust estimate [normalised 0..1]
``dob_d_hat``       (N, 3)     online DOB estimate d̂ logged by the vehicle [m/s², NED]
``accel_sp_dob``    (N, 3)     DOB-compensated acceleration command [m/s², NED]
==================  =========  =====================================================
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from hexaid.core.rotations import norm_last
from hexaid.errors import InputError, MissingSignalError, notice

__all__ = [
    "CHANNELS",
    "Channel",
    "TopicInfo",
    "Flight",
]

#: canonical channel name -> (number of columns or 0 for a 1-D array, unit, description)
CHANNELS: Mapping[str, tuple[int, str, str]] = {
    "accel": (3, "m/s^2", "IMU specific force, body FRD"),
    "gyro": (3, "rad/s", "body angular rate, body FRD"),
    "rates_sp": (3, "rad/s", "body angular rate setpoint [roll, pitch, yaw], body FRD"),
    "attitude": (4, "1", "attitude quaternion [w,x,y,z], body to NED"),
    "attitude_sp": (4, "1", "attitude setpoint quaternion [w,x,y,z], body to NED"),
    "thrust_sp": (0, "normalized", "collective thrust setpoint, positive up"),
    "thrust_cmd": (0, "normalized", "thrust sent to the mixer, positive up"),
    "accel_sp": (3, "m/s^2", "applied acceleration setpoint, NED"),
    "position": (3, "m", "local position, NED"),
    "velocity": (3, "m/s", "local velocity, NED"),
    "position_sp": (3, "m", "local position setpoint, NED"),
    "velocity_sp": (3, "m/s", "local velocity setpoint, NED"),
    "hover_thrust": (0, "normalized", "hover thrust estimate"),
    "dob_d_hat": (3, "m/s^2", "online DOB disturbance estimate, NED"),
    "accel_sp_dob": (3, "m/s^2", "DOB-compensated acceleration command, NED"),
}


@dataclass(frozen=True)
class Channel:
    """One canonical signal with its own time base.

    Attributes
    ----------
    name : str
        Canonical name (a key of :data:`CHANNELS`).
    t_s : ndarray, shape (N,) [s]
        Sample times since the log's start, strictly increasing after import.
    values : ndarray, shape (N,) or (N, k)
        Samples in SI units and the frames of :data:`CHANNELS`, time on the first axis.
    source : str
        The raw topic/message and field(s) it came from, e.g.
        ``"sensor_combined.accelerometer_m_s2[0..2]"``.
    units : str
        Unit of ``values`` (``"normalized"`` or ``"N"`` for thrust).
    """

    name: str
    t_s: np.ndarray
    values: np.ndarray
    source: str
    units: str = ""

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=np.float64)
        v = np.asarray(self.values, dtype=np.float64)
        if t.ndim != 1 or v.shape[:1] != t.shape:
            raise ValueError(
                f"channel {self.name}: t_s shape {t.shape} does not match values {v.shape}"
            )
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "values", v)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @functools.cached_property
    def rate_hz(self) -> float:
        """Median sample rate [Hz] (0 when fewer than two samples); computed once (the
        channel's arrays are never changed in place)."""
        if len(self) < 2:
            return 0.0
        dt = np.diff(self.t_s)
        dt = dt[dt > 0]
        return float(1.0 / np.median(dt, overwrite_input=True)) if dt.size else 0.0

    def between(self, t0_s: float, t1_s: float) -> "Channel":
        """The samples with ``t0_s <= t < t1_s``."""
        m = (self.t_s >= t0_s) & (self.t_s < t1_s)
        return dataclasses.replace(self, t_s=self.t_s[m], values=self.values[m])

    def interp(self, t_s: np.ndarray) -> np.ndarray:
        """Linear interpolation onto ``t_s`` [s] (held constant beyond the ends).

        Quaternions are interpolated component-wise and re-normalised, with the sign of
        consecutive samples made continuous first (exact enough at log rates).
        """
        t_s = np.asarray(t_s, dtype=np.float64)
        v = self.values
        if len(self) == 0:
            raise MissingSignalError(f"channel {self.name} has no samples")
        if v.ndim == 1:
            return np.interp(t_s, self.t_s, v)
        if v.shape[1] == 4 and self.units == "1":
            v = _continuous_quaternions(v)
        out = np.empty((t_s.shape[0], v.shape[1]))
        for k in range(v.shape[1]):
            out[:, k] = np.interp(t_s, self.t_s, v[:, k])
        if v.shape[1] == 4 and self.units == "1":
            for a in range(0, out.shape[0], 65_536):     # in blocks that stay in the cache
                block = out[a:a + 65_536]
                block /= norm_last(block, keepdims=True)
        return out


def _continuous_quaternions(q: np.ndarray) -> np.ndarray:
    """Flip signs so that consecutive quaternions have a positive dot product."""
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    turn = dots < 0
    if not turn.any():
        return q            # continuous already (q itself; the caller only reads it)
    q = q.copy()
    flips = np.cumsum(turn) % 2
    q[1:][flips == 1] *= -1
    return q


@dataclass(frozen=True)
class TopicInfo:
    """What a log holds of one topic (ULog), message type (MAVLink) or channel (MCAP).

    Attributes
    ----------
    count : int
        Messages over all instances / systems.
    rate_hz : float
        Message rate over the span where the topic is present [Hz], all instances.
    instances : dict[str, int]
        Count per instance (multi-instance id, or ``"sysid:compid"`` for MAVLink).
    """

    count: int
    rate_hz: float
    instances: dict[str, int]


@dataclass(frozen=True)
class Flight:
    """A flight log in the canonical model, whatever format it came from.

    Attributes
    ----------
    path : Path
        The log file.
    format : str
        ``"ulog"``, ``"tlog"``, ``"bin"`` or ``"mcap"``.
    channels : dict[str, Channel]
        Canonical channels found (see :data:`CHANNELS`).
    topics : dict[str, TopicInfo]
        Every topic / message type in the log with its counts.
    params : dict[str, float]
        Autopilot parameters (PX4 / ArduPilot names).
    info : dict[str, Any]
        Free-form metadata (system name, software version, link latency, ...).
    start_time_utc : datetime or None
        Absolute start of the log when the log has it.
    duration_s : float
        Span of the log's data [s].
    warnings : list[str]
        Data-quality findings of the import (dropouts, truncation, conversions).
    """

    path: Path
    format: str
    channels: dict[str, Channel]
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    params: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    start_time_utc: datetime | None = None
    duration_s: float = 0.0
    warnings: list[str] = field(default_factory=list)

    def has(self, name: str) -> bool:
        """True when channel ``name`` is present with at least two samples."""
        ch = self.channels.get(name)
        return ch is not None and len(ch) >= 2

    def channel(self, name: str) -> Channel:
        """The channel ``name``; :class:`MissingSignalError` naming the file when absent."""
        if not self.has(name):
            if name in self.channels:   # present, but too short to use (a cut log)
                n = len(self.channels[name])
                raise MissingSignalError(
                    f"the '{name}' channel of this {self.format} log has {n} sample"
                    f"{'' if n == 1 else 's'} (at least 2 needed; cut short or corrupt?)",
                    path=self.path,
                )
            have = ", ".join(sorted(self.channels)) or "none"
            raise MissingSignalError(
                f"no '{name}' channel in this {self.format} log (channels found: {have})",
                path=self.path,
            )
        return self.channels[name]

    def resample(
        self,
        names: Iterable[str],
        rate_hz: float | None = None,
        t_s: np.ndarray | None = None,
        t0_s: float | None = None,
        t1_s: float | None = None,
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Put several channels on one uniform time grid by linear interpolation.

        Parameters
        ----------
        names : iterable of str
            Channels to resample.
        rate_hz : float, optional [Hz]
            Grid rate; default the rate of the first channel.
        t_s : ndarray, optional [s]
            An explicit grid (overrides ``rate_hz``, ``t0_s``, ``t1_s``).
        t0_s, t1_s : float, optional [s]
            Grid span; default the span common to all channels.

        Returns
        -------
        t_s : ndarray (M,) [s]
        values : dict[str, ndarray]
        """
        names = list(names)
        chans = [self.channel(n) for n in names]
        if t_s is None:
            if rate_hz is None:
                rate_hz = chans[0].rate_hz
            if not rate_hz or rate_hz <= 0:
                raise InputError(f"resample rate_hz={rate_hz} must be positive")
            lo = max(c.t_s[0] for c in chans) if t0_s is None else t0_s
            hi = min(c.t_s[-1] for c in chans) if t1_s is None else t1_s
            if hi <= lo:
                raise MissingSignalError(
                    f"channels {', '.join(names)} do not overlap in time", path=self.path
                )
            n = int(np.floor((hi - lo) * rate_hz + 1e-9)) + 1
            t_s = lo + np.arange(n) / rate_hz
        t_s = np.asarray(t_s, dtype=np.float64)
        return t_s, {n: c.interp(t_s) for n, c in zip(names, chans)}

    def to_pandas(self, names: Iterable[str] | None = None, rate_hz: float | None = None):
        """The channels as one :class:`pandas.DataFrame` on a common grid.

        Columns are ``<channel>_<component>`` (``accel_x``, ``attitude_w`` ...), the index
        is ``t_s`` [s].  ``names`` defaults to every channel present.
        """
        import pandas as pd

        names = [n for n in (names or self.channels) if self.has(n)]
        t, vals = self.resample(names, rate_hz=rate_hz)
        cols: dict[str, np.ndarray] = {}
        for n in names:
            v = vals[n]
            if v.ndim == 1:
                cols[n] = v
            else:
                labels = _component_labels(n, v.shape[1])
                for k, lab in enumerate(labels):
                    cols[f"{n}_{lab}"] = v[:, k]
        return pd.DataFrame(cols, index=pd.Index(t, name="t_s"))

    def summary(self) -> dict[str, Any]:
        """The JSON of ``hexaid info`` (DESIGN.md): format, duration, topics, channels."""
        return {
            "format": self.format,
            "path": str(self.path),
            "duration_s": float(self.duration_s),
            "start_time_utc": None if self.start_time_utc is None
            else self.start_time_utc.isoformat(),
            "topics": {
                k: {"count": v.count, "rate_hz": v.rate_hz, "instances": dict(v.instances)}
                for k, v in sorted(self.topics.items())
            },
            "channels": {
                k: {"source": c.source, "count": len(c), "rate_hz": c.rate_hz, "units": c.units}
                for k, c in sorted(self.channels.items())
            },
            "warnings": list(self.warnings),
        }


def _component_labels(name: str, k: int) -> list[str]:
    if k == 4:
        return ["w", "x", "y", "z"]
    if k == 3 and name in ("accel", "gyro"):
        return ["x", "y", "z"]
    if k == 3:
        return ["n", "e", "d"]
    return [str(i) for i in range(k)]


def topic_rate_hz(timestamps_s: np.ndarray) -> float:
    """Message rate over the span where a topic is present [Hz]."""
    ts = np.asarray(timestamps_s, dtype=np.float64)
    if ts.size < 2:
        return 0.0
    span = float(ts.max() - ts.min())
    return float((ts.size - 1) / span) if span > 0 else 0.0


def clean_time_base(
    name: str, t_s: np.ndarray, values: np.ndarray, warnings: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    """Sort by time and drop duplicate or non-finite stamps, noting what was dropped."""
    t_s = np.asarray(t_s, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    # a finite sum of all stamps and values says all are finite (NaN and inf propagate;
    # a sum that overflows only sends the check to the per-sample test)
    if np.isfinite(np.sum(t_s)) and np.isfinite(np.sum(values)):
        if t_s.base is not None or values.base is not None:
            # compact copies; arrays that own their memory and need no cleaning are kept
            # (a channel never holds a view into a larger buffer)
            t_s, values = t_s.copy(), values.copy()
    else:
        ok = np.isfinite(t_s)
        if values.ndim == 1:
            ok &= np.isfinite(values)
        else:
            ok &= np.all(np.isfinite(values), axis=1)
        if not ok.all():
            warnings.append(notice("samples-dropped", f"{name}: dropped {int((~ok).sum())} "
                                   "samples with non-finite values", channel=name))
        t_s, values = t_s[ok], values[ok]
    if t_s.size > 1 and np.any(np.diff(t_s) <= 0):
        order = np.argsort(t_s, kind="stable")
        t_s, values = t_s[order], values[order]
        keep = np.concatenate([[True], np.diff(t_s) > 0])
        if not keep.all():
            warnings.append(notice("samples-dropped", f"{name}: dropped {int((~keep).sum())} "
                                   "samples with repeated timestamps", channel=name))
        t_s, values = t_s[keep], values[keep]
    return t_s, values


def find_gaps(name: str, t_s: np.ndarray, warnings: list[str], factor: float = 5.0) -> None:
    """Add a warning for dropouts: gaps longer than ``factor`` × the median interval."""
    if t_s.size < 3:
        return
    dt = np.diff(t_s)
    lo = float(np.min(dt))
    if lo > 0 and float(np.max(dt)) <= factor * lo:
        return      # no interval beyond factor x the shortest, so none beyond factor x the median
    med = float(np.median(dt))
    if med <= 0:
        return
    gaps = dt > factor * med
    if gaps.any():
        worst = float(dt[gaps].max())
        at = float(t_s[:-1][gaps][np.argmax(dt[gaps])])
        warnings.append(notice(
            "gap", f"{name}: {int(gaps.sum())} dropouts (gaps over {factor:g}x the median "
            f"{med * 1e3:.1f} ms; longest {worst:.3f} s at t={at:.2f} s)", channel=name, seconds=at))
