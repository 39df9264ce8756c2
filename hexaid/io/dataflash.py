"""ArduPilot DataFlash logs (``.bin``) -> :class:`Flight`, read through pymavlink.

Channel sources: ``IMU`` (instance 0; AccX..Z [m/s²], GyrX..Z [rad/s]), ``ATT``
(Roll/Pitch/Yaw and DesRoll/DesPitch/DesYaw [deg]; ArduCopter 4.6+ logs them in ``ANG``,
read where ``ATT`` lacks them), ``RATE`` (RDes/PDes/YDes [deg/s] -> ``rates_sp``; R/P/Y ->
``gyro`` where RATE is logged faster than IMU, as with ATTITUDE_FAST but not IMU_FAST:
the same INS_GYRO_FILTER gyro),
``XKF1``/``NKF1`` core 0 (PN..PD [m], VN..VD [m/s]); time from ``TimeUS``; parameters
from ``PARM``.

The thrust command (``thrust_sp`` and ``thrust_cmd``) is ArduCopter's throttle out,
``motors->get_throttle()``: ``RATE.AOut`` where RATE is logged faster than CTUN (fast
attitude logging: the loop rate), else ``CTUN.ThO``.  The throttle out is what the
mixer gets: after the angle boost (``1 / cos tilt``) and the motors' throttle filter (2 Hz
in the altitude-holding modes), before each motor's thrust linearisation
(``MOT_THST_EXPO``, which makes thrust proportional to it) and with the battery
compensation that keeps it so.  ``CTUN.ThI``, the throttle in before both, is read only
when the log has no throttle out: a model driven by it would lead the vehicle by the
throttle filter's lag and see the boost as a gain.  ``CTUN.ThH`` -> ``hover_thrust``
(the learned throttle out at hover), all 0..1.
ArduCopter before 3.3 stamps messages with ``TimeMS`` (ms) and names the throttle fields
``ThrIn``/``ThrOut`` (0..1000); both are read (a warning says so).  Time is seconds since the
earliest ``TimeUS`` in the log (vehicle clock); ``Flight.start_time_utc`` comes from the
first message with a wall-clock stamp.
"""

from __future__ import annotations

import contextlib
import math
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hexaid.core.rotations import euler_to_quat
from hexaid.errors import LogFormatError, notice
from hexaid.io.flight import Channel, Flight, TopicInfo, clean_time_base, find_gaps, topic_rate_hz
from hexaid.io.mavconn import open_log, quiet
from hexaid.io.pages import trim_heap
from hexaid.io.timecheck import utc_from_epoch

__all__ = ["read_dataflash"]


def read_dataflash(path: str | Path) -> Flight:
    """Read an ArduPilot DataFlash ``.bin`` into a :class:`Flight` (``format="bin"``;
    channels in SI units, NED/FRD, ``t_s`` [s] since the earliest ``TimeUS``; ``topics``
    counts every message type)."""
    with quiet():                    # pymavlink prints every bad header it skips
        return _read_dataflash(Path(path))


def _first_field(msg, names: tuple[str, ...]) -> float:
    """The first of ``names`` that the message has, as a float (NaN when none)."""
    for name in names:
        v = getattr(msg, name, None)
        if v is not None:
            return float(v)
    return math.nan


# fields per message, each with its older names (ArduCopter 3.2: ThrIn, ThrOut; no IMU
# instance or EKF core field); a field the log does not have is NaN
_KEEP = {
    "IMU": (("I",), ("AccX",), ("AccY",), ("AccZ",), ("GyrX",), ("GyrY",), ("GyrZ",)),
    "ATT": (("Roll",), ("Pitch",), ("Yaw",), ("DesRoll",), ("DesPitch",), ("DesYaw",)),
    "CTUN": (("ThI", "ThrIn"), ("ThO", "ThrOut"), ("ThH", "ThrHov")),
    "RATE": (("RDes",), ("PDes",), ("YDes",), ("AOut",), ("R",), ("P",), ("Y",)),
    "ANG": (("Roll",), ("Pitch",), ("Yaw",), ("DesRoll",), ("DesPitch",), ("DesYaw",)),
    "XKF1": (("C",), ("PN",), ("PE",), ("PD",), ("VN",), ("VE",), ("VD",)),
    "NKF1": (("C",), ("PN",), ("PE",), ("PD",), ("VN",), ("VE",), ("VD",)),
    "EKF1": (("C",), ("PN",), ("PE",), ("PD",), ("VN",), ("VE",), ("VD",)),
}


@dataclass
class _Messages:
    """What one pass over a DataFlash log collected.

    Attributes
    ----------
    counts : dict[str, Counter]
        Message type -> instance -> message count.
    tus : dict[str, list of float]
        Message type -> ``TimeUS`` of each message [µs since boot].
    rows : dict[str, list]
        Message type of :data:`_KEEP` -> ``(TimeUS [µs], field values)`` per message.
    params, info : dict
        ``PARM`` values and log facts (``ver_sw``).
    first_wall : (float, float) or None
        ``(wall clock [s since epoch], TimeUS [µs])`` of the first stamped message.
    error : str or None
        Why reading stopped early.
    time_ms : int
        Messages stamped in ``TimeMS`` (before ArduPilot 3.3).
    n : int
        Messages read.
    """

    counts: dict[str, Counter] = field(default_factory=lambda: defaultdict(Counter))
    tus: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    rows: dict[str, list] = field(default_factory=lambda: defaultdict(list))
    params: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    first_wall: tuple[float, float] | None = None
    error: str | None = None
    time_ms: int = 0
    n: int = 0


def _read_messages(conn) -> _Messages:
    """One pass of pymavlink's reader over the log (closed at the end)."""
    m = _Messages()
    counts, tus, rows, params, info = m.counts, m.tus, m.rows, m.params, m.info
    try:
        while True:
            try:
                msg = conn.recv_msg()
            except Exception as exc:
                m.error = f"{type(exc).__name__}: {exc}"
                break
            if msg is None:
                break
            mtype = msg.get_type()
            m.n += 1
            fmt = getattr(msg, "fmt", None)
            inst_field = getattr(fmt, "instance_field", None)
            inst = str(getattr(msg, inst_field, 0)) if inst_field else "0"
            counts[mtype][inst] += 1
            t_us = getattr(msg, "TimeUS", None)
            if t_us is None and getattr(msg, "TimeMS", None) is not None:
                t_us = float(msg.TimeMS) * 1e3     # ArduPilot before 3.3: milliseconds
                m.time_ms += 1
            if t_us is not None:
                tus[mtype].append(float(t_us))
                wall = float(getattr(msg, "_timestamp", math.nan))
                if m.first_wall is None and math.isfinite(wall):
                    m.first_wall = (wall, float(t_us))
            if mtype == "PARM":
                params[str(msg.Name)] = float(msg.Value)
            elif mtype == "MSG" and "ver_sw" not in info and "Ardu" in str(msg.Message):
                info["ver_sw"] = str(msg.Message)
            elif mtype in _KEEP and t_us is not None:
                rows[mtype].append((float(t_us), tuple(_first_field(msg, names)
                                                       for names in _KEEP[mtype])))
    finally:
        with contextlib.suppress(Exception):
            conn.close()
    return m


def _raw_channels(rows: dict[str, list], t0_us: float
                  ) -> dict[str, tuple[np.ndarray, np.ndarray, str, str]]:
    """Canonical channel name -> ``(t [s since t0_us], values in SI, source, units)`` from
    the kept rows (IMU instance 0, EKF core 0, angles in radians, throttle 0..1)."""
    raw: dict[str, tuple[np.ndarray, np.ndarray, str, str]] = {}

    def arr(mtype: str) -> tuple[np.ndarray, np.ndarray]:
        r = rows.get(mtype, [])
        t = (np.array([a for a, _ in r], dtype=np.float64) - t0_us) * 1e-6
        v = np.array([b for _, b in r], dtype=np.float64).reshape(len(r), -1)
        return t, v

    if rows.get("IMU"):
        t, v = arr("IMU")
        v[:, 0] = np.nan_to_num(v[:, 0], nan=0.0)   # no instance field: one IMU
        sel = v[:, 0] == v[:, 0].min()
        raw["accel"] = (t[sel], v[sel, 1:4], f"IMU[{int(v[:, 0].min())}].AccX..AccZ", "m/s^2")
        raw["gyro"] = (t[sel], v[sel, 4:7], f"IMU[{int(v[:, 0].min())}].GyrX..GyrZ", "rad/s")
    for mt in ("ATT", "ANG"):
        if not rows.get(mt):
            continue
        t, v = arr(mt)
        if "attitude" not in raw and np.isfinite(v[:, 0:3]).all():
            raw["attitude"] = (t, euler_to_quat(np.radians(v[:, 0:3])),
                               f"{mt}.Roll,Pitch,Yaw (deg, ZYX -> quaternion)", "1")
        if "attitude_sp" not in raw and np.isfinite(v[:, 3:6]).all():
            raw["attitude_sp"] = (t, euler_to_quat(np.radians(v[:, 3:6])),
                                  f"{mt}.DesRoll,DesPitch,DesYaw (deg, ZYX -> quaternion; the "
                                  "target after ATC_INPUT_TC shaping)", "1")
    if rows.get("RATE"):
        t, v = arr("RATE")
        raw["rates_sp"] = (t, np.radians(v[:, :3]), "RATE.RDes,PDes,YDes (deg/s)", "rad/s")
        gyro = raw.get("gyro")
        if np.isfinite(v[:, 4:7]).all() and (gyro is None or len(t) > 1.5 * len(gyro[0])):
            # fast attitude logging without IMU_FAST: RATE holds the same (INS_GYRO_FILTER)
            # gyro as IMU, at the loop rate, beside its setpoint
            raw["gyro"] = (t, np.radians(v[:, 4:7]), "RATE.R,P,Y (deg/s; the filtered gyro "
                           "the rate loop used)", "rad/s")
    if rows.get("CTUN"):
        t, v = arr("CTUN")
        for k, (name, fld) in enumerate((("thrust_in", "ThI"), ("thrust_cmd", "ThO"),
                                         ("hover_thrust", "ThH"))):
            if not np.isnan(v[:, k]).all():
                scale = 1e-3 if np.nanmax(np.abs(v[:, k]), initial=0.0) > 2.0 else 1.0  # 3.2: 0..1000
                raw[name] = (t, v[:, k] * scale, f"CTUN.{fld}" + (" / 1000" if scale < 1 else ""),
                             "normalized")
    _throttle_out(rows, raw, arr)
    for ek in ("XKF1", "NKF1", "EKF1"):
        if rows.get(ek):
            t, v = arr(ek)
            sel = (v[:, 0] == 0) | np.isnan(v[:, 0])
            raw["position"] = (t[sel], v[sel, 1:4], f"{ek}[0].PN,PE,PD", "m")
            raw["velocity"] = (t[sel], v[sel, 4:7], f"{ek}[0].VN,VE,VD", "m/s")
            break
    return raw


def _throttle_out(rows, raw, arr) -> None:
    """``thrust_sp`` and ``thrust_cmd``: the throttle out, from ``RATE.AOut`` when RATE is
    logged faster than CTUN, else ``CTUN.ThO``; ``CTUN.ThI`` only without either (module
    docstring).  ``thrust_in`` (ThI) is not a channel: it is dropped here."""
    thr_in = raw.pop("thrust_in", None)
    out = raw.get("thrust_cmd")
    if rows.get("RATE"):
        t, v = arr("RATE")
        aout = v[:, 3]
        if np.isfinite(aout).all() and (out is None or len(t) > 1.5 * len(out[0])):
            out = (t, aout, "RATE.AOut (throttle out)", "normalized")
    if out is not None:
        raw["thrust_cmd"] = out
        raw["thrust_sp"] = (out[0], out[1], out[2] + " = motors throttle out", out[3])
    elif thr_in is not None:
        raw["thrust_sp"] = (thr_in[0], thr_in[1], thr_in[2] + " (throttle in: the log has no "
                            "throttle out)", thr_in[3])


def _read_dataflash(path: Path) -> Flight:
    m = _read_messages(open_log(path))
    warnings: list[str] = []
    info = m.info
    if m.n == 0:
        extra = f" ({m.error})" if m.error else ""
        raise LogFormatError(f"no DataFlash message found{extra}", path=path)
    if m.error:
        warnings.append(notice("reading-stopped", f"reading stopped early ({m.error}); data "
                               "up to there imported"))
    if m.time_ms:
        info["time_field"] = "TimeMS (ms)"
        warnings.append(notice("old-log-format",
                               f"{m.time_ms} messages carry TimeMS (an ArduPilot log before 3.3): "
                               "times at 1 ms resolution"))

    all_t = np.concatenate([np.asarray(v) for v in m.tus.values()]) if m.tus else np.zeros(0)
    t0_us = float(all_t.min()) if all_t.size else 0.0
    raw = _raw_channels(m.rows, t0_us)
    channels: dict[str, Channel] = {}
    for name, (t, v, source, units) in raw.items():
        ts, vs = clean_time_base(name, t, v, warnings)
        find_gaps(name, ts, warnings)
        channels[name] = Channel(name, ts, vs, source=source, units=units)
        del t, v, ts, vs
        trim_heap()
    if not channels:
        warnings.append(notice("no-channel", "no canonical channel found in this DataFlash log "
                               f"(messages: {', '.join(sorted(m.counts))[:300]})"))

    topics = {}
    for mtype, per in m.counts.items():
        t = np.asarray(m.tus.get(mtype, []), dtype=np.float64) * 1e-6
        topics[mtype] = TopicInfo(int(sum(per.values())), topic_rate_hz(t),
                                  dict(sorted(per.items())))
    start = None
    if m.first_wall is not None and m.first_wall[0] > 1e9:
        start = utc_from_epoch(m.first_wall[0] - (m.first_wall[1] - t0_us) * 1e-6)
        if start is not None:
            info["start_time_utc"] = start.isoformat()
    info["time_origin"] = "earliest TimeUS in the log (vehicle clock)"
    info["boot_time_origin_s"] = t0_us * 1e-6
    duration = float((all_t.max() - all_t.min()) * 1e-6) if all_t.size else 0.0
    return Flight(path=path, format="bin", channels=channels, topics=topics, params=m.params,
                  info=info, start_time_utc=start, duration_s=duration, warnings=warnings)
