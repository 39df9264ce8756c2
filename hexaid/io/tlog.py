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

from hexaid.core.frames import G_MPS2
from hexaid.core.rotations import euler_to_quat
from hexaid.errors import InputError, LogFormatError
from hexaid.io.flight import Channel, Flight, TopicInfo, clean_time_base, find_gaps, topic_rate_hz
from hexaid.io.mavconn import open_log, quiet
from hexaid.io.pages import trim_heap
from hexaid.io.timecheck import utc_from_epoch
from hexaid.io.tlog_clock import BootClock, valid_rx

__all__ = [
    "read_tlog",
    "MAV_AUTOPILOT_INVALID",
    "MAV_AUTOPILOT_ARDUPILOTMEGA",
    "MAV_AUTOPILOT_PX4",
    "MAV_TYPE_GCS",
    "MAV_FRAME_LOCAL_NED",
]

MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_GCS = 6
MAV_FRAME_LOCAL_NED = 1

#: ATTITUDE_TARGET type_mask bits
_AT_THRUST_IGNORE = 64
_AT_ATTITUDE_IGNORE = 128
#: POSITION_TARGET_LOCAL_NED type_mask bits (x, y, z ignore for position, velocity, accel)
_PT_POS_IGNORE = 1 | 2 | 4
_PT_VEL_IGNORE = 8 | 16 | 32
_PT_ACC_IGNORE = 64 | 128 | 256
_PT_FORCE_SET = 512

_MG_TO_MPS2 = G_MPS2 * 1e-3
_UNIX_EPOCH_US = 1e15          # time_usec above this is Unix time, not time since boot

#: message type -> fields kept for the channel mapping (time field first)
_WANTED: dict[str, tuple[str, ...]] = {
    "HIGHRES_IMU": ("time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro",
                    "fields_updated", "id"),
    "SCALED_IMU": ("time_boot_ms", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro"),
    "SCALED_IMU2": ("time_boot_ms", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro"),
    "SCALED_IMU3": ("time_boot_ms", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro"),
    "RAW_IMU": ("time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "id"),
    "ATTITUDE_QUATERNION": ("time_boot_ms", "q1", "q2", "q3", "q4"),
    "ATTITUDE": ("time_boot_ms", "roll", "pitch", "yaw"),
    "ATTITUDE_TARGET": ("time_boot_ms", "type_mask", "q", "thrust"),
    "LOCAL_POSITION_NED": ("time_boot_ms", "x", "y", "z", "vx", "vy", "vz"),
    "POSITION_TARGET_LOCAL_NED": ("time_boot_ms", "coordinate_frame", "type_mask",
                                  "x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz"),
    "DEBUG_VECT": ("time_usec", "name", "x", "y", "z"),
    "PARAM_VALUE": ("param_id", "param_value", "param_type"),
}
_DEBUG_VECT_CHANNELS = {"DOB_DHAT": "dob_d_hat", "DOB_ACMD": "accel_sp_dob"}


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
    fast = scan_tlog(path, _WANTED)  # vectorised; None -> pymavlink's loop below
    if fast is not None:
        trim_heap()                      # the scan's temporaries
        fill_scan(fast, sc, _WANTED)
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
            fields = _WANTED.get(mtype)
            if fields is not None:
                sc.data[src][mtype].append((rx, tuple(getattr(msg, f, 0) for f in fields)))
    finally:
        bar.close()
        with contextlib.suppress(Exception):
            conn.close()
    for per in sc.data.values():  # column-wise, as the fast scan gives them
        for mtype in per:
            per[mtype] = Rows.from_tuples(per[mtype], len(_WANTED[mtype]))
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
                    f"several autopilot systems ({', '.join(map(str, ap_systems))}): using "
                    f"system {system}, the one with most messages (choose with system=)")
            cands = [src for src in autopilots if src[0] == system]
        else:
            gcs = {s for (s, _), (typ, ap) in sc.heartbeats.items()
                   if typ == MAV_TYPE_GCS or ap == MAV_AUTOPILOT_INVALID}
            pool = Counter({src: n for src, n in sc.per_src.items() if src[0] not in gcs})
            if not pool:
                pool = Counter(sc.per_src)
            system = pool.most_common(1)[0][0][0]
            cands = []
            warnings.append(f"no autopilot HEARTBEAT in the log: using system {system}, "
                            "the one with most messages")
        comps = Counter({c: n for (s, c), n in sc.per_src.items() if s == system})
    if component is not None:
        if component not in comps:
            raise InputError(f"no messages from MAVLink component {system}:{component} "
                             f"(components: {', '.join(map(str, sorted(comps)))})", path=path)
        return system, component
    if cands:
        return max(cands, key=lambda src: sc.per_src[src])
    return system, comps.most_common(1)[0][0]


def _pick(sc: _Scan, src: tuple[int, int], mtype: str, strict: bool) -> tuple[Any, str]:
    """Rows of ``mtype`` from ``src`` (or the system's other busiest component), taken out
    of ``sc.data`` for every source (each type is read once: its decoded messages are
    freed as soon as its channels are built)."""
    from hexaid.io.tlog_scan import Rows

    rows = sc.data.get(src, {}).get(mtype, Rows.empty(len(_WANTED[mtype])))
    best: tuple[Any, str] = (rows, f"{src[0]}:{src[1]}")
    if not (rows or strict):
        best = (Rows.empty(len(_WANTED[mtype])), "")
        for (s, c), per in sc.data.items():
            if s == src[0] and mtype in per and len(per[mtype]) > len(best[0]):
                best = (per[mtype], f"{s}:{c}")
    for per in sc.data.values():
        per.pop(mtype, None)
    return best



@dataclass
class _Ctx:
    """What the channel readers of one tlog share: the scan, the chosen source, its clock."""

    sc: _Scan
    src: tuple[int, int]
    strict: bool
    clock: BootClock
    boot_epoch_s: float | None
    autopilot: int | None
    warnings: list[str]
    raw: dict[str, tuple[np.ndarray, np.ndarray, str, str]] = field(default_factory=dict)

    def pick(self, mtype: str):
        """The rows of ``mtype`` from the chosen source (:func:`_pick`)."""
        return _pick(self.sc, self.src, mtype, self.strict)[0]

    def times(self, rows, mtype: str, field_name: str) -> np.ndarray:
        """The rows' times on the system's continuous boot clock [s]."""
        clock, warnings, boot_epoch_s = self.clock, self.warnings, self.boot_epoch_s
        rx, v = rows.rx, rows.col(0, np.float64)
        if field_name == "time_boot_ms":
            return clock.align(rx, v * 1e-3)
        t = v * 1e-6
        if np.nanmedian(v) > _UNIX_EPOCH_US:
            if boot_epoch_s is not None:
                warnings.append(f"{mtype}.time_usec is Unix time: converted to boot time "
                                "with SYSTEM_TIME")
                t = t - boot_epoch_s
            else:
                warnings.append(f"{mtype}.time_usec is Unix time and there is no SYSTEM_TIME: "
                                "its samples are placed on the boot clock by the receive "
                                "offset")
                ok = valid_rx(rx)
                t = t - float(np.median(t[ok] - rx[ok])) - float(np.median(clock.rx - clock.boot)
                                                                 if clock.boot.size else 0.0)
        return clock.align(rx, t)

    def put(self, name: str, t: np.ndarray, v: np.ndarray, source: str, units: str) -> None:
        """Keep a channel's raw samples (made a :class:`Channel` at the end)."""
        self.raw[name] = (t, v, source, units)
        trim_heap()


# each message type's channels in a function of its own: its decoded rows and
# temporaries are freed on return, before the next type's are made

def _imu(ctx: _Ctx) -> None:
    # --- IMU
    imu_done = False
    rows = ctx.pick("HIGHRES_IMU")
    if rows:
        ids = rows.col(8, np.int64)
        rows = rows.take(ids == ids.min())
        fu = rows.col(7, np.int64)
        f = rows.block(1, 7)
        t = ctx.times(rows, "HIGHRES_IMU", "time_usec")
        if np.all(fu == 0):
            acc_ok = gyr_ok = np.ones(len(rows), dtype=bool)
        else:
            acc_ok, gyr_ok = (fu & 0b111) == 0b111, (fu & 0b111000) == 0b111000
        ctx.put("accel", t[acc_ok], f[acc_ok, :3], f"HIGHRES_IMU[{ids.min()}].xacc..zacc", "m/s^2")
        ctx.put("gyro", t[gyr_ok], f[gyr_ok, 3:], f"HIGHRES_IMU[{ids.min()}].xgyro..zgyro", "rad/s")
        imu_done = True
    for mtype in ("SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3"):
        if imu_done:
            break
        rows = ctx.pick(mtype)
        if rows:
            f = rows.block(1, 7)
            t = ctx.times(rows, mtype, "time_boot_ms")
            ctx.put("accel", t, f[:, :3] * _MG_TO_MPS2, f"{mtype}.xacc..zacc (mG)", "m/s^2")
            ctx.put("gyro", t, f[:, 3:] * 1e-3, f"{mtype}.xgyro..zgyro (mrad/s)", "rad/s")
            imu_done = True
    if not imu_done:
        rows = ctx.pick("RAW_IMU")
        if rows and ctx.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
            ids = rows.col(7, np.int64)
            rows = rows.take(ids == ids.min())
            f = rows.block(1, 7)
            t = ctx.times(rows, "RAW_IMU", "time_usec")
            ctx.put("accel", t, f[:, :3] * _MG_TO_MPS2, "RAW_IMU.xacc..zacc (ArduPilot mG)", "m/s^2")
            ctx.put("gyro", t, f[:, 3:] * 1e-3, "RAW_IMU.xgyro..zgyro (ArduPilot mrad/s)", "rad/s")
            ctx.warnings.append("accel/gyro from RAW_IMU, assuming ArduPilot's scaling (mG, mrad/s); "
                            "no HIGHRES_IMU or SCALED_IMU in the log")
        elif rows:
            ctx.warnings.append("RAW_IMU skipped: raw sensor counts of a non-ArduPilot ctx.autopilot "
                            "have no known scale; no accel/gyro channel")

def _attitude(ctx: _Ctx) -> None:
    # --- attitude
    rows = ctx.pick("ATTITUDE_QUATERNION")
    if rows:
        q = rows.block(1, 5)
        ctx.put("attitude", ctx.times(rows, "ATTITUDE_QUATERNION", "time_boot_ms"), q,
            "ATTITUDE_QUATERNION.q1..q4", "1")
    else:
        rows = ctx.pick("ATTITUDE")
        if rows:
            e = rows.block(1, 4)
            ctx.put("attitude", ctx.times(rows, "ATTITUDE", "time_boot_ms"), euler_to_quat(e),
                "ATTITUDE.roll,pitch,yaw (ZYX Euler -> quaternion)", "1")

def _attitude_target(ctx: _Ctx) -> None:
    rows = ctx.pick("ATTITUDE_TARGET")
    if rows:
        t = ctx.times(rows, "ATTITUDE_TARGET", "time_boot_ms")
        mask = rows.col(1, np.int64)
        q = rows.col(2, np.float64).reshape(len(rows), -1)
        thr = rows.col(3, np.float64)
        a_ok = (mask & _AT_ATTITUDE_IGNORE) == 0
        t_ok = (mask & _AT_THRUST_IGNORE) == 0
        if a_ok.any():
            ctx.put("attitude_sp", t[a_ok], q[a_ok], "ATTITUDE_TARGET.q", "1")
        if t_ok.any():
            ctx.put("thrust_sp", t[t_ok], thr[t_ok], "ATTITUDE_TARGET.thrust", "normalized")

def _position(ctx: _Ctx) -> None:
    rows = ctx.pick("LOCAL_POSITION_NED")
    if rows:
        t = ctx.times(rows, "LOCAL_POSITION_NED", "time_boot_ms")
        f = rows.block(1, 7)
        ctx.put("position", t, f[:, :3], "LOCAL_POSITION_NED.x,y,z", "m")
        ctx.put("velocity", t, f[:, 3:], "LOCAL_POSITION_NED.vx,vy,vz", "m/s")

def _position_target(ctx: _Ctx) -> None:
    rows = ctx.pick("POSITION_TARGET_LOCAL_NED")
    if rows:
        t = ctx.times(rows, "POSITION_TARGET_LOCAL_NED", "time_boot_ms")
        frame = rows.col(1, np.int64)
        mask = rows.col(2, np.int64)
        f = rows.block(3, 12)
        ned = frame == MAV_FRAME_LOCAL_NED
        if (~ned).any():
            ctx.warnings.append(f"POSITION_TARGET_LOCAL_NED: {int((~ned).sum())} messages in "
                            f"frames {sorted(set(frame[~ned].tolist()))} (not LOCAL_NED) skipped")
        for name, bits, cols, unit, extra in (
                ("position_sp", _PT_POS_IGNORE, slice(0, 3), "m", 0),
                ("velocity_sp", _PT_VEL_IGNORE, slice(3, 6), "m/s", 0),
                ("accel_sp", _PT_ACC_IGNORE, slice(6, 9), "m/s^2", _PT_FORCE_SET)):
            ok = ned & ((mask & (bits | extra)) == 0)
            partial = ned & ((mask & bits) != 0) & ((mask & bits) != bits)
            if partial.any():
                ctx.warnings.append(f"POSITION_TARGET_LOCAL_NED: {int(partial.sum())} {name} "
                                "samples with only some axes set were skipped")
            if ok.any():
                lab = {"position_sp": "x,y,z", "velocity_sp": "vx,vy,vz",
                       "accel_sp": "afx,afy,afz"}[name]
                ctx.put(name, t[ok], f[ok, cols], f"POSITION_TARGET_LOCAL_NED.{lab}", unit)

def _debug_vect(ctx: _Ctx) -> None:
    rows = ctx.pick("DEBUG_VECT")
    vec_names = np.asarray(rows.col(1)) if rows else None     # str or object (few distinct)
    labels = set(vec_names.tolist()) if rows else set()
    for vec_name, ch in _DEBUG_VECT_CHANNELS.items():
        hit = np.zeros(len(rows), dtype=bool)
        for lab in labels:
            if str(lab).rstrip("\x00") == vec_name:
                hit |= vec_names == lab
        sel = rows.take(hit) if rows else rows
        if sel:
            ctx.put(ch, ctx.times(sel, "DEBUG_VECT", "time_usec"), sel.block(2, 5),
                f"DEBUG_VECT[{vec_name}].x,y,z", "m/s^2")

#: the channel readers, in the order they run (their warnings come in this order)
_CHANNEL_READERS = (_imu, _attitude, _attitude_target, _position, _position_target, _debug_vect)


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
    ctx = _Ctx(sc, src, strict, clock, boot_epoch_s, autopilot, warnings)
    for reader in _CHANNEL_READERS:
        reader(ctx)

    params: dict[str, float] = {}
    prow, _ = _pick(sc, src, "PARAM_VALUE", strict)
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
        warnings.append(f"{sc.bad} bad chunks skipped (bad CRC, garbage bytes or a partial "
                        f"packet: {top})")
    if sc.error:
        warnings.append(f"reading stopped early ({sc.error}); data up to there imported")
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
                warnings.append(f"{name}: {dropped} zero quaternions dropped")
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
        warnings.append(f"{n_bad_rx} receive timestamps implausible (over 3 days from the "
                        "median) and ignored for rates and duration")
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
            warnings.append(f"receive stamps are not wall-clock times (first {first:.3f} s "
                            "since the epoch): no start_time_utc")
    info.update(clock.latency())
    boot_utc = utc_from_epoch(boot_epoch_s)
    if boot_utc is not None:
        info["vehicle_boot_time_utc"] = boot_utc.isoformat()
    elif boot_epoch_s is not None:
        warnings.append(f"the vehicle's boot time ({boot_epoch_s:.6g} s since 1970) is not a "
                        "plausible date (corrupt SYSTEM_TIME?); not used")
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

