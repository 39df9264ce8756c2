"""MAVLink telemetry logs (``.tlog``) -> :class:`Flight`.

The messages come from the vectorised scan :mod:`hexaid.io.tlog_scan` (pymavlink's loop,
``mavutil.mavlink_connection`` with the ``ardupilotmega`` dialect and ``robust_parsing=True``,
when the scan declines a file); this module maps them onto the canonical channels of
:mod:`hexaid.io.flight` (SI units, NED/FRD, quaternions ``[w, x, y, z]`` body to NED).

tlog channel sources, first match wins:

=================  ========================================================================
channel            messages [units on the wire -> SI]
=================  ========================================================================
``accel``/``gyro`` ``HIGHRES_IMU`` (m/s², rad/s; lowest ``id``), else ``SCALED_IMU``,
                   ``SCALED_IMU2``, ``SCALED_IMU3`` (mG -> ×9.80665e-3 m/s², mrad/s -> ×1e-3
                   rad/s), else ``RAW_IMU`` **only from an ArduPilot autopilot**, whose
                   firmware sends RAW_IMU already scaled to mG / mrad/s (a warning says so);
                   a RAW_IMU of any other autopilot is in sensor counts and is skipped.
``attitude``       ``ATTITUDE_QUATERNION`` (q1..q4 = w, x, y, z), else ``ATTITUDE``
                   (roll, pitch, yaw [rad], ZYX -> quaternion).
``attitude_sp``    ``ATTITUDE_TARGET.q`` unless ``type_mask`` bit 7 (attitude ignored).
``thrust_sp``      ``ATTITUDE_TARGET.thrust`` [0..1, up] unless ``type_mask`` bit 6.
``position`` ...   ``LOCAL_POSITION_NED`` x, y, z [m], vx, vy, vz [m/s].
``*_sp``           ``POSITION_TARGET_LOCAL_NED`` in ``MAV_FRAME_LOCAL_NED``: position,
                   velocity and acceleration setpoints, each only from messages whose
                   ``type_mask`` marks all three axes as used (ignored fields are not data;
                   ``afx..afz`` with the FORCE bit set are forces and are skipped).
``dob_d_hat``      ``DEBUG_VECT`` named ``DOB_DHAT``; ``accel_sp_dob``: ``DOB_ACMD``.
=================  ========================================================================

Time. Every channel sample is stamped with the message's own ``time_boot_ms`` /
``time_usec`` (vehicle clock), in seconds since the earliest boot time of the chosen
system in the log.  The ground station's receive stamp (the tlog's 8-byte big-endian µs
prefix) is only metadata: ``Flight.start_time_utc`` is the first receive stamp, and
``info["link_latency_s"]`` is ``median(d - envelope(d))`` with ``d = receive - boot`` and
``envelope`` a straight line through the per-window minima of ``d`` (clock offset plus
drift).  It is the delay *above the fastest delivered message*: an absolute path delay is
not observable without synchronised clocks.  A ``time_boot_ms`` that goes backwards by
more than 1 s on two consecutive messages (reboot, or the 49.7-day uint32 wrap) starts a
new boot segment; segments are joined on the receive clock and a warning says so.

Systems. ``system=None`` picks the autopilot: the sysid whose ``HEARTBEAT`` has
``autopilot != MAV_AUTOPILOT_INVALID (8)`` and ``type != MAV_TYPE_GCS (6)`` (the one with
most messages if several, with a warning).  ``Flight.topics`` counts every message type over
all systems, with ``instances`` per ``"sysid:compid"``.  Bad CRCs, garbage bytes and a
trailing partial packet are skipped by pymavlink and counted in one warning.
Parameters come from ``PARAM_VALUE`` of the chosen system (integer parameters of a PX4
autopilot are decoded from the bytes PX4 copies into the float, as QGroundControl does).
"""

from __future__ import annotations

import contextlib
import math
import struct
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hexaid.errors import InputError, LogFormatError, notice
from hexaid.io.flight import Channel, Flight, TopicInfo, clean_time_base, find_gaps, topic_rate_hz
from hexaid.io.mavconn import open_log, quiet
from hexaid.io.pages import trim_heap
from hexaid.io.timecheck import utc_from_epoch
from hexaid.io.tlog_channels import (
    _UNIX_EPOCH_US,
    CHANNEL_READERS,
    MAV_AUTOPILOT_INVALID,
    MAV_AUTOPILOT_PX4,
    MAV_TYPE_GCS,
    WANTED,
    ChannelContext,
    pick,
)
from hexaid.io.tlog_clock import BootClock, valid_rx

__all__ = ["read_tlog"]




def read_tlog(path: str | Path, system: int | None = None, component: int | None = None) -> Flight:
    """Read a MAVLink ``.tlog`` into a :class:`Flight` (:func:`hexaid.io.mavlink.read_mavlink`
    documents the parameters)."""
    with quiet():
        return _read_tlog(Path(path), system, component)


@dataclass
class _Scan:
    """Everything one pass over a tlog collects (plain Python containers)."""

    counts: dict[str, Counter] = field(default_factory=lambda: defaultdict(Counter))
    rx: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    heartbeats: dict[tuple[int, int], tuple[int, int]] = field(default_factory=dict)
    per_src: Counter = field(default_factory=Counter)
    #: (sys, comp) -> type -> list of (rx, field tuple)
    data: dict[tuple[int, int], dict[str, list]] = field(
        default_factory=lambda: defaultdict(lambda: defaultdict(list)))
    #: sys -> list of (rx, time_boot_ms) in file order
    boot: dict[int, list[tuple[float, int]]] = field(default_factory=lambda: defaultdict(list))
    #: sys -> list of (time_unix_usec, time_boot_ms) from SYSTEM_TIME
    system_time: dict[int, list[tuple[int, int]]] = field(
        default_factory=lambda: defaultdict(list))
    bad: int = 0
    bad_reasons: Counter = field(default_factory=Counter)
    first_rx: float | None = None
    error: str | None = None
    n_messages: int = 0



def _scan_tlog(path: Path) -> _Scan:
    from hexaid.io.tlog_rows import Rows
    from hexaid.io.tlog_scan import fill_scan, scan_tlog

    sc = _Scan()
    fast = scan_tlog(path, WANTED)  # vectorised; None -> pymavlink's loop below
    if fast is not None:
        trim_heap()                      # the scan's temporaries
        fill_scan(fast, sc, WANTED)
        del fast
        trim_heap()
        return sc
    conn = open_log(path)
    from hexaid.progress import Progress

    bar = Progress(f"reading {path.name}", path.stat().st_size)
    try:
        while True:
            if sc.n_messages % 4096 == 0:
                bar.update(conn.f.tell())
            try:
                msg = conn.recv_msg()
            except Exception as exc:  # a defect pymavlink does not recover from
                sc.error = f"{type(exc).__name__}: {exc}"
                break
            if msg is None:
                break
            mtype = msg.get_type()
            rx = float(getattr(msg, "_timestamp", math.nan))
            if mtype == "BAD_DATA":
                sc.bad += 1
                reason = str(getattr(msg, "reason", "bad data"))
                sc.bad_reasons[" ".join(reason.split()[:3])] += 1
                continue
            sc.n_messages += 1
            src = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
            sc.counts[mtype][f"{src[0]}:{src[1]}"] += 1
            sc.rx[mtype].append(rx)
            sc.per_src[src] += 1
            if sc.first_rx is None:
                sc.first_rx = rx
            if mtype == "HEARTBEAT":
                sc.heartbeats[src] = (int(msg.type), int(msg.autopilot))
            elif mtype == "SYSTEM_TIME":
                sc.system_time[src[0]].append((int(msg.time_unix_usec), int(msg.time_boot_ms)))
            tb = getattr(msg, "time_boot_ms", None)
            if tb is not None:
                sc.boot[src[0]].append((rx, int(tb)))
            fields = WANTED.get(mtype)
            if fields is not None:
                sc.data[src][mtype].append((rx, tuple(getattr(msg, f, 0) for f in fields)))
    finally:
        bar.close()
        with contextlib.suppress(Exception):
            conn.close()
    for per in sc.data.values():  # column-wise, as the fast scan gives them
        for mtype in per:
            per[mtype] = Rows.from_tuples(per[mtype], len(WANTED[mtype]))
    for s, seq in sc.boot.items():
        sc.boot[s] = (np.array([r for r, _ in seq], dtype=np.float64),
                      np.array([b for _, b in seq], dtype=np.int64))
    return sc


def _choose_source(sc: _Scan, path: Path, system: int | None, component: int | None,
                   warnings: list[str]) -> tuple[int, int]:
    systems = sorted({s for s, _ in sc.per_src})
    autopilots = [src for src, (typ, ap) in sc.heartbeats.items()
                  if ap != MAV_AUTOPILOT_INVALID and typ != MAV_TYPE_GCS]
    if system is not None:
        if system not in systems:
            raise InputError(f"no messages from MAVLink system {system} "
                             f"(systems in the log: {', '.join(map(str, systems))})", path=path)
        cands = [src for src in autopilots if src[0] == system]
        comps = Counter({c: n for (s, c), n in sc.per_src.items() if s == system})
    else:
        ap_systems = sorted({s for s, _ in autopilots},
                            key=lambda s: -sum(n for (q, _), n in sc.per_src.items() if q == s))
        if ap_systems:
            system = ap_systems[0]
            if len(ap_systems) > 1:
                warnings.append(
                    notice("source-chosen",
                           f"several autopilot systems ({', '.join(map(str, ap_systems))}): using "
                           f"system {system}, the one with most messages (choose with system=)"))
            cands = [src for src in autopilots if src[0] == system]
        else:
            gcs = {s for (s, _), (typ, ap) in sc.heartbeats.items()
                   if typ == MAV_TYPE_GCS or ap == MAV_AUTOPILOT_INVALID}
            pool = Counter({src: n for src, n in sc.per_src.items() if src[0] not in gcs})
            if not pool:
                pool = Counter(sc.per_src)
            system = pool.most_common(1)[0][0][0]
            cands = []
            warnings.append(notice("source-chosen",
                                   f"no autopilot HEARTBEAT in the log: using system {system}, "
                                   "the one with most messages"))
        comps = Counter({c: n for (s, c), n in sc.per_src.items() if s == system})
    if component is not None:
        if component not in comps:
            raise InputError(f"no messages from MAVLink component {system}:{component} "
                             f"(components: {', '.join(map(str, sorted(comps)))})", path=path)
        return system, component
    if cands:
        return max(cands, key=lambda src: sc.per_src[src])
    return system, comps.most_common(1)[0][0]



def _read_tlog(path: Path, system: int | None, component: int | None) -> Flight:
    sc = _scan_tlog(path)
    warnings = _scan_warnings(sc, path)
    src = _choose_source(sc, path, system, component, warnings)
    strict = component is not None
    clock = BootClock(sc.boot.get(src[0], (np.zeros(0), np.zeros(0))), warnings)
    sc.boot.clear()                  # the clock holds what it needs
    # topics first: the receive stamps are freed before the channels are built
    topics, (lo, hi), n_bad_rx, first_ok_rx = _topics(sc)

    ap_rows = [v for (s, c), v in sc.heartbeats.items() if (s, c) == src]
    autopilot = ap_rows[0][1] if ap_rows else None
    boot_epoch_s = _boot_epoch_s(sc, src[0])
    ctx = ChannelContext(sc, src, strict, clock, boot_epoch_s, autopilot, warnings)
    for reader in CHANNEL_READERS:
        reader(ctx)

    params: dict[str, float] = {}
    prow, _ = pick(sc, src, "PARAM_VALUE", strict)
    for pid, val, ptype in zip(prow.col(0).tolist(), prow.col(1).tolist(), prow.col(2).tolist(),
                               strict=True):
        params[str(pid).rstrip("\x00")] = _param_value(float(val), int(ptype), autopilot)
    sc.data.clear()                  # the decoded messages: every channel has its copy now
    channels, t0 = _channels(ctx.raw, clock, warnings)
    info, start = _info(sc, src, clock, t0, n_bad_rx, first_ok_rx, boot_epoch_s, warnings)
    return Flight(path=path, format="tlog", channels=channels, topics=topics, params=params,
                  info=info, start_time_utc=start, duration_s=hi - lo, warnings=warnings)


def _scan_warnings(sc: _Scan, path: Path) -> list[str]:
    """The scan's own warnings (bad chunks, an early stop); no message at all is an error."""
    warnings: list[str] = []
    if sc.n_messages == 0:
        what = f"{sc.bad} bad chunks, " if sc.bad else ""
        extra = f"; reader stopped: {sc.error}" if sc.error else ""
        raise LogFormatError(f"no valid MAVLink message found ({what}file size "
                             f"{path.stat().st_size} B){extra}", path=path)
    if sc.bad:
        top = ", ".join(f"{r} ×{n}" for r, n in sc.bad_reasons.most_common(2))
        warnings.append(notice("bad-chunks", f"{sc.bad} bad chunks skipped (bad CRC, garbage "
                               f"bytes or a partial packet: {top})"))
    if sc.error:
        warnings.append(notice("reading-stopped", f"reading stopped early ({sc.error}); data "
                               "up to there imported"))
    return warnings


def _topics(sc: _Scan) -> tuple[dict[str, TopicInfo], tuple[float, float], int, float | None]:
    """``Flight.topics``, the span of the plausible receive stamps [s], how many are not
    plausible, and the first plausible one; the scan's receive stamps are freed."""
    topics = {}
    all_rx = []
    for mtype, per in sc.counts.items():
        rx = np.asarray(sc.rx[mtype], dtype=np.float64)
        all_rx.append(rx)
        topics[mtype] = TopicInfo(count=int(sum(per.values())), rate_hz=0.0,
                                  instances=dict(sorted(per.items())))
    rx_all = np.concatenate(all_rx) if all_rx else np.zeros(0)
    del all_rx
    ok_all = valid_rx(rx_all)
    lo, hi = (float(rx_all[ok_all].min()), float(rx_all[ok_all].max())) if ok_all.any() \
        else (0.0, 0.0)
    n_bad_rx = int((~ok_all).sum())
    first_ok_rx = float(rx_all[ok_all][0]) if ok_all.any() else None
    del rx_all, ok_all
    for mtype in topics:
        rx = np.asarray(sc.rx.pop(mtype), dtype=np.float64)
        rx = rx[(rx >= lo) & (rx <= hi)]
        topics[mtype] = TopicInfo(topics[mtype].count, topic_rate_hz(rx), topics[mtype].instances)
        del rx
    sc.rx.clear()
    return topics, (lo, hi), n_bad_rx, first_ok_rx


def _boot_epoch_s(sc: _Scan, system: int) -> float | None:
    """The system's boot time [s since 1970] from its SYSTEM_TIME messages, or None."""
    boot_epoch_s = None
    st = sc.system_time.get(system, [])
    st = [(u, b) for u, b in st if u > _UNIX_EPOCH_US]
    if st:
        boot_epoch_s = float(np.median([u * 1e-6 - b * 1e-3 for u, b in st]))
    return boot_epoch_s


def _channels(raw: dict, clock: BootClock, warnings: list[str]) -> tuple[dict[str, Channel], float]:
    """The channels from the readers' raw samples (freed one by one), on a time origin at
    the system's earliest boot time; and that origin [s on the boot clock]."""
    # --- time origin: earliest boot time of the system
    t_all = [v[0] for v in raw.values() if v[0].size]
    if clock.boot.size:
        t_all.append(clock.aligned)
    t0 = float(min(np.nanmin(t) for t in t_all)) if t_all else 0.0
    del t_all

    channels: dict[str, Channel] = {}
    for name in list(raw):
        t, v, source, units = raw.pop(name)     # freed once its channel is made
        if v.ndim == 2 and v.shape[1] == 4:
            v, dropped = _normalise_quaternions(v)
            if dropped:
                warnings.append(notice("samples-dropped", f"{name}: {dropped} zero quaternions dropped"))
            t = t[np.isfinite(v[:, 0])] if dropped else t
            v = v[np.isfinite(v[:, 0])] if dropped else v
        ts, vs = clean_time_base(name, t - t0, v, warnings)
        find_gaps(name, ts, warnings)
        channels[name] = Channel(name, ts, vs, source=source, units=units)
        del t, v, ts, vs
        trim_heap()
    return channels, t0


def _info(sc: _Scan, src: tuple[int, int], clock: BootClock, t0: float, n_bad_rx: int,
          first_ok_rx: float | None, boot_epoch_s: float | None, warnings: list[str]
          ) -> tuple[dict[str, Any], Any]:
    """``Flight.info`` and the start time (UTC, from the first receive stamp, or None)."""
    ap_rows = [v for (s, c), v in sc.heartbeats.items() if (s, c) == src]
    if n_bad_rx:
        warnings.append(notice("implausible-timestamps",
                               f"{n_bad_rx} receive timestamps implausible (over 3 days from the "
                               "median) and ignored for rates and duration"))
    start = None
    info: dict[str, Any] = {
        "system": src[0], "component": src[1],
        "systems": {f"{s}:{c}": {"type": typ, "autopilot": ap}
                    for (s, c), (typ, ap) in sorted(sc.heartbeats.items())},
        "bad_chunks": sc.bad,
        "time_origin": "earliest boot time of the chosen system (vehicle clock)",
        "boot_time_origin_s": t0,
        "boot_segments": len(clock.shift_s),
    }
    if ap_rows:
        info["mav_type"], info["autopilot"] = ap_rows[0]
    if sc.first_rx is not None and math.isfinite(sc.first_rx) and first_ok_rx is not None:
        first = first_ok_rx
        info["receive_time_start_s"] = first
        start = utc_from_epoch(first)  # 2001-2100: a wall-clock stamp
        if start is not None:
            info["start_time_utc"] = start.isoformat()
        else:
            warnings.append(notice("no-wall-clock",
                                   f"receive stamps are not wall-clock times (first {first:.3f} s "
                                   "since the epoch): no start_time_utc"))
    info.update(clock.latency())
    boot_utc = utc_from_epoch(boot_epoch_s)
    if boot_utc is not None:
        info["vehicle_boot_time_utc"] = boot_utc.isoformat()
    elif boot_epoch_s is not None:
        warnings.append(notice("no-wall-clock",
                               f"the vehicle's boot time ({boot_epoch_s:.6g} s since 1970) is not a "
                               "plausible date (corrupt SYSTEM_TIME?); not used"))
    return info, start


#: MAV_PARAM_TYPE (UINT8 .. INT32) -> struct format of the bytes PX4 copies into param_value
_PARAM_BYTEWISE = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}


def _param_value(value: float, param_type: int, autopilot: int | None) -> float:
    """A PARAM_VALUE as a number: PX4 sends integer parameters bytewise in the float."""
    fmt = _PARAM_BYTEWISE.get(param_type)
    if autopilot != MAV_AUTOPILOT_PX4 or fmt is None:
        return value
    raw = struct.pack("<f", value)
    return float(struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0])


def _normalise_quaternions(q: np.ndarray) -> tuple[np.ndarray, int]:
    n = np.linalg.norm(q, axis=1)
    bad = ~(n > 1e-6)
    out = q / np.where(bad, 1.0, n)[:, None]
    out[bad] = np.nan
    return out, int(bad.sum())

