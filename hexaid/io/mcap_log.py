"""ROS 2 MCAP recordings (PX4 uXRCE-DDS topics, sensor_msgs / geometry_msgs, MAVROS) -> Flight.

The file is read with ``mcap`` (records, chunks) and decoded with ``mcap_ros2.decoder``
from the schemas embedded in the file (no ROS install).  This module maps topics onto the
canonical channels of :mod:`hexaid.io.flight`.

PX4 topics ``[<ns>]/fmu/out/<topic>[_v<N>]`` are NED/FRD already (field names of
:mod:`hexaid.sim.px4_topics`):

=====================================================  ===================================
topic.field                                            channel
=====================================================  ===================================
``sensor_combined.accelerometer_m_s2``                 ``accel`` (at ``timestamp +
                                                       accelerometer_timestamp_relative``)
``sensor_combined.gyro_rad``                           ``gyro``
``vehicle_attitude.q``                                 ``attitude``
``vehicle_attitude_setpoint.q_d``                      ``attitude_sp``
``vehicle_attitude_setpoint.thrust_body[2]``           ``thrust_sp = -thrust_body[2]``
                                                       (old generation: ``thrust``)
``vehicle_thrust_setpoint.xyz[2]``                     ``thrust_cmd = -xyz[2]``
``vehicle_local_position.x..vz``                       ``position``, ``velocity``
``vehicle_local_position_setpoint.acceleration``       ``accel_sp`` (else
                                                       ``trajectory_setpoint.acceleration``,
                                                       else ``dob_status.accel_sp``)
``trajectory_setpoint.position`` / ``.velocity``       ``position_sp`` / ``velocity_sp`` (else
                                                       ``vehicle_local_position_setpoint``)
``hover_thrust_estimate.hover_thrust``                 ``hover_thrust``
``dob_status.d_hat`` / ``.accel_sp_dob``               ``dob_d_hat`` / ``accel_sp_dob``
=====================================================  ===================================

Their times are the messages' own clocks [µs since boot], not the MCAP log time, as in
:mod:`hexaid.io.ulog`: measurements and estimates use ``timestamp_sample`` where the topic
has it (rows where it is 0 keep ``timestamp``); setpoints and commands use ``timestamp``.
A channel's first source with finite samples wins.

Standard and MAVROS messages are ROS ENU / FLU and converted on the way in (a warning
states each conversion): ``sensor_msgs/msg/Imu`` (``accel``, ``gyro``: FLU -> FRD
``(x, -y, -z)``; ``orientation`` -> ``attitude`` unless its covariance[0] is -1),
``geometry_msgs/msg/PoseStamped`` (``position``: ENU -> NED ``(y, x, -z)``;
``orientation``), ``geometry_msgs/msg/TwistStamped`` on a ``velocity_local`` topic
(``velocity``), ``mavros_msgs/msg/AttitudeTarget`` (``attitude_sp``, ``thrust_sp``,
``type_mask`` respected) and ``mavros_msgs/msg/PositionTarget`` (``*_sp`` in ENU,
``type_mask`` respected).  A quaternion ``q_enu_flu`` becomes
``q_ned_frd = q(NED<-ENU) ⊗ q_enu_flu ⊗ q(FLU<-FRD)``.  Their times are the header
stamps (the log time when a stamp is zero).

When PX4 (boot clock) and ROS (header / log clock) channels are mixed, the PX4 times are
moved onto the log clock by the median of ``log_time - timestamp`` and a warning says so.
``t_s`` is seconds since the earliest ``timestamp`` of the PX4 topics (as a ULog's start;
a ``timestamp_sample`` before it gives a slightly negative time), or since the earliest
sample of any channel when ROS clocks are involved.  ``start_time_utc`` is the wall clock
of ``t_s = 0`` estimated from the log times (their median offset, so it carries the
recorder's delivery delay).

Parameters come from a ``px4_params`` metadata record (``name -> "float32 <value>"`` or
``"int32 <value>"``, as :mod:`hexaid.sim.write_mcap` writes them) when the file has one.

Topics whose schema cannot be decoded (no embedded definition of a nested type, a
protobuf or other non-ros2msg encoding, a broken definition) give a warning naming the
topic; the rest is imported.  Chunks with a CRC or decompression error are skipped with a
warning; a file cut short keeps what was read before the cut.
"""

from __future__ import annotations

import contextlib
import io
import re
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from hexaid.core.rotations import quat_multiply
from hexaid.errors import InputError, LogFormatError
from hexaid.io.flight import Channel, Flight, TopicInfo, clean_time_base, find_gaps, topic_rate_hz
from hexaid.io.timecheck import utc_from_epoch

__all__ = ["read_mcap", "enu_to_ned", "flu_to_frd", "quat_enu_flu_to_ned_frd"]

_S2 = np.sqrt(0.5)
#: q(NED <- ENU): 180° about (x + y)/sqrt(2);  q(FLU <- FRD): 180° about x
_Q_NED_ENU = np.array([0.0, _S2, _S2, 0.0])
_Q_FLU_FRD = np.array([0.0, 1.0, 0.0, 0.0])
_RELATIVE_TIMESTAMP_INVALID = 0x7FFFFFFF
_PX4_RE = re.compile(r"(?:^|/)fmu/out/([a-z0-9_]+?)(?:_v\d+)?$")


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """Earth-frame vectors ENU -> NED: ``(x, y, z) -> (y, x, -z)``.

    Parameters
    ----------
    v : ndarray (..., 3) [any unit, ENU]

    Returns
    -------
    ndarray (..., 3) [same unit, NED]
    """
    v = np.asarray(v, dtype=np.float64)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body-frame vectors FLU -> FRD: ``(x, y, z) -> (x, -y, -z)``.

    Parameters
    ----------
    v : ndarray (..., 3) [any unit, body FLU]

    Returns
    -------
    ndarray (..., 3) [same unit, body FRD]
    """
    v = np.asarray(v, dtype=np.float64)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


def quat_enu_flu_to_ned_frd(q: np.ndarray) -> np.ndarray:
    """Attitude quaternions ``[w, x, y, z]`` FLU -> ENU into FRD -> NED, shape (N, 4).

    ``q_ned_frd = q(NED<-ENU) ⊗ q_enu_flu ⊗ q(FLU<-FRD)``; e.g. a level vehicle with
    ENU yaw 0 (nose east) has NED yaw +90°.

    Parameters
    ----------
    q : ndarray (..., 4)
        Attitude quaternions ``[w, x, y, z]``, body FLU to earth ENU (ROS convention).

    Returns
    -------
    ndarray (..., 4)
        The same attitudes, body FRD to earth NED.
    """
    q = np.asarray(q, dtype=np.float64)
    return quat_multiply(quat_multiply(_Q_NED_ENU, q), _Q_FLU_FRD)


# ------------------------------------------------------------------------ reading


@dataclass
class _Topic:
    name: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    channel_ids: list[int] = field(default_factory=list)
    log_ns: list[int] = field(default_factory=list)
    data: list[bytes] = field(default_factory=list)
    per_channel: dict[int, int] = field(default_factory=lambda: defaultdict(int))


def _scan(path: Path, warnings: list[str]) -> tuple[dict, dict, dict, str, dict]:
    """One linear pass: schemas, channels and raw messages, tolerant of damaged chunks."""
    from mcap.records import Channel as McapChannel
    from mcap.records import Chunk, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk

    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    msgs: dict[int, list[tuple[int, bytes]]] = defaultdict(list)
    metadata: dict[str, dict[str, str]] = {}
    profile = ""
    size = path.stat().st_size
    bad_chunks = 0

    def take(rec) -> None:
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, McapChannel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            msgs[rec.channel_id].append((rec.log_time, rec.data))
        elif isinstance(rec, Metadata):
            metadata[rec.name] = dict(rec.metadata)

    with open(path, "rb") as fh:
        reader = StreamReader(fh, emit_chunks=True, record_size_limit=max(size, 1024))
        try:
            for rec in reader.records:
                if isinstance(rec, Header):
                    profile = rec.profile
                elif isinstance(rec, Chunk):
                    try:
                        parts = breakup_chunk(rec, validate_crc=True)
                    except Exception as exc:
                        bad_chunks += 1
                        if bad_chunks <= 3:
                            warnings.append(f"a chunk ({rec.message_start_time * 1e-9:.3f}-"
                                            f"{rec.message_end_time * 1e-9:.3f} s log time) "
                                            f"skipped: {type(exc).__name__}: {exc}")
                        continue
                    for part in parts:
                        take(part)
                else:
                    take(rec)
        except Exception as exc:  # truncation or a damaged record: keep what was read
            n = sum(len(v) for v in msgs.values())
            if not channels:
                raise LogFormatError(f"not a readable MCAP file ({type(exc).__name__}: "
                                     f"{exc})", path=path) from None
            warnings.append(f"file damaged or cut short ({type(exc).__name__}: {exc}); "
                            f"{n} messages read before that were imported")
    if bad_chunks > 3:
        warnings.append(f"{bad_chunks} damaged chunks skipped in total")
    return schemas, channels, msgs, profile, metadata


def _decoder(topic: _Topic, schema, warnings: list[str]) -> Callable[[bytes], Any] | None:
    from mcap_ros2.decoder import DecoderFactory

    if topic.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
        enc = topic.message_encoding
        senc = schema.encoding if schema is not None else "none"
        warnings.append(f"{topic.name}: message encoding '{enc}' with schema encoding "
                        f"'{senc}' ({topic.schema_name or 'no schema'}) cannot be decoded "
                        "(only ros2msg/CDR); topic not imported")
        return None
    try:
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            dec = DecoderFactory().decoder_for(topic.message_encoding, schema)
            if dec is not None and topic.data:
                dec(topic.data[0])
    except Exception as exc:
        msg = " ".join(str(exc).split())
        m = re.search(r'field "([^"]+)" with type "\{ftype.type\}"', msg)
        if m:  # mcap_ros2 leaves the type unformatted: find it in the schema text
            t = re.search(rf"^\s*(\S+)\s+{re.escape(m.group(1))}\b", schema.data.decode(
                errors="replace"), flags=re.MULTILINE)
            msg = msg.replace("{ftype.type}", t.group(1) if t else "?")
        warnings.append(f"{topic.name}: schema {topic.schema_name} cannot be decoded "
                        f"({type(exc).__name__}: {msg}); topic not imported")
        return None
    return dec


def _get(msg: Any, path: str) -> Any:
    for part in path.split("."):
        msg = getattr(msg, part)
    return msg


def _has(msg: Any, path: str) -> bool:
    try:
        _get(msg, path)
        return True
    except AttributeError:
        return False


def _vec(msgs: list, path: str, n: int) -> np.ndarray:
    return np.array([list(_get(m, path))[:n] for m in msgs], dtype=np.float64).reshape(-1, n)


def _scalar(msgs: list, path: str) -> np.ndarray:
    return np.array([float(_get(m, path)) for m in msgs], dtype=np.float64)


def _xyz(msgs: list, path: str) -> np.ndarray:
    return np.array([[float(_get(m, f"{path}.{a}")) for a in "xyz"] for m in msgs],
                    dtype=np.float64).reshape(-1, 3)


def _quat_wxyz(msgs: list, path: str) -> np.ndarray:
    return np.array([[float(_get(m, f"{path}.{a}")) for a in "wxyz"] for m in msgs],
                    dtype=np.float64).reshape(-1, 4)


@dataclass
class _Candidate:
    """One possible source of a canonical channel."""

    priority: tuple
    t_native_s: np.ndarray
    base: str          # "px4" (boot clock) or "ros" (header stamp / log clock)
    values: np.ndarray
    source: str
    units: str
    log_s: np.ndarray


def read_mcap(path: str | Path) -> Flight:
    """Read a ROS 2 MCAP recording into a :class:`Flight`.

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file.

    Returns
    -------
    Flight
        ``format="mcap"``; channels in SI units, NED/FRD, ``t_s`` [s] since the earliest
        sample; ``topics`` lists every channel of the file (also those without messages)
        with its message count and rate.

    Raises
    ------
    LogFormatError
        The file has no readable MCAP structure or no channel at all.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file", path=path)
    warnings: list[str] = []
    schemas, channels, msgs, profile, metadata = _scan(path, warnings)
    if not channels:
        raise LogFormatError("MCAP file holds no channels", path=path)

    topics: dict[str, _Topic] = {}
    for cid, ch in sorted(channels.items()):
        sch = schemas.get(ch.schema_id)
        tp = topics.get(ch.topic)
        if tp is None:
            tp = topics[ch.topic] = _Topic(ch.topic, sch.name if sch else "",
                                           sch.encoding if sch else "", ch.message_encoding)
        tp.channel_ids.append(cid)
        tp.per_channel[cid] = len(msgs.get(cid, []))
        for log_ns, data in msgs.get(cid, []):
            tp.log_ns.append(log_ns)
            tp.data.append(data)

    cands: dict[str, list[_Candidate]] = defaultdict(list)
    conversions: set[str] = set()
    px4_first_s: list[float] = []
    for tp in topics.values():
        if not tp.data:
            continue
        sch = schemas.get(channels[tp.channel_ids[0]].schema_id)
        dec = _decoder(tp, sch, warnings)
        if dec is None:
            continue
        px4 = _PX4_RE.search(tp.name)
        handler = None
        if px4 and px4.group(1) in _PX4_HANDLERS:
            handler = _PX4_HANDLERS[px4.group(1)]
        else:
            short = tp.schema_name.replace("/msg/", "/")
            handler = _ROS_HANDLERS.get(short)
        if handler is None:
            continue
        decoded, log_s, failed = [], [], 0
        order = np.argsort(np.asarray(tp.log_ns), kind="stable")
        for i in order:
            try:
                decoded.append(dec(tp.data[i]))
                log_s.append(tp.log_ns[i] * 1e-9)
            except Exception:
                failed += 1
        if failed:
            warnings.append(f"{tp.name}: {failed} of {len(tp.data)} messages could not be "
                            "decoded and were skipped")
        if not decoded:
            continue
        if px4 and _has(decoded[0], "timestamp"):
            px4_first_s.append(min(float(m.timestamp) for m in decoded) * 1e-6)
        try:
            handler(tp.name, decoded, np.asarray(log_s), cands, conversions)
        except (AttributeError, TypeError, ValueError) as exc:
            warnings.append(f"{tp.name}: {tp.schema_name} lacks the expected fields "
                            f"({type(exc).__name__}: {exc}); topic not imported")
    for c in sorted(conversions):
        warnings.append(c)

    chosen: dict[str, _Candidate] = {}
    for name, lst in cands.items():
        for cand in sorted(lst, key=lambda c: c.priority):
            v = cand.values
            fin = np.isfinite(v) if v.ndim == 1 else np.all(np.isfinite(v), axis=1)
            if fin.any():
                chosen[name] = cand
                break

    # --- one clock for all channels
    bases = {c.base for c in chosen.values()}
    offset_s = 0.0
    if bases == {"px4", "ros"}:
        d = np.concatenate([c.log_s - c.t_native_s for c in chosen.values() if c.base == "px4"])
        offset_s = float(np.median(d))
        warnings.append("PX4 boot-clock and ROS-clock topics are mixed: PX4 timestamps moved "
                        f"onto the log clock by the median offset {offset_s:.6f} s")
    t_abs = {n: c.t_native_s + (offset_s if c.base == "px4" and "ros" in bases else 0.0)
             for n, c in chosen.items()}
    t0 = min((float(np.nanmin(t)) for t in t_abs.values() if t.size), default=0.0)
    if bases == {"px4"} and px4_first_s:
        t0 = min(px4_first_s)   # as a ULog's start: the earliest ``timestamp``

    start = None
    if chosen:
        if "ros" in bases:
            wall0 = t0
        else:
            d = np.concatenate([c.log_s - c.t_native_s for c in chosen.values()])
            wall0 = t0 + float(np.median(d))
        start = utc_from_epoch(wall0)
    else:
        first = min((min(tp.log_ns) for tp in topics.values() if tp.log_ns), default=0) * 1e-9
        start = utc_from_epoch(first)

    out: dict[str, Channel] = {}
    for name, c in chosen.items():
        v = c.values
        if v.ndim == 2 and v.shape[1] == 4:
            n = np.linalg.norm(v, axis=1)
            good = n > 1e-6
            v = np.where(good[:, None], v / np.where(good, n, 1.0)[:, None], np.nan)
        ts, vs = clean_time_base(name, t_abs[name] - t0, v, warnings)
        find_gaps(name, ts, warnings)
        out[name] = Channel(name, ts, vs, source=c.source, units=c.units)

    tinfo: dict[str, TopicInfo] = {}
    all_log = []
    for tp in topics.values():
        ls = np.asarray(tp.log_ns, dtype=np.float64) * 1e-9
        all_log.append(ls)
        tinfo[tp.name] = TopicInfo(count=len(tp.data), rate_hz=topic_rate_hz(ls),
                                   instances={str(k): int(v) for k, v in tp.per_channel.items()})
    all_log_s = np.concatenate(all_log) if all_log else np.zeros(0)
    duration = float(all_log_s.max() - all_log_s.min()) if all_log_s.size else 0.0
    info: dict[str, Any] = {
        "profile": profile,
        "time_origin": ("earliest PX4 timestamp (boot clock)" if bases == {"px4"}
                        else "earliest channel sample (log / header-stamp clock)"),
        "boot_time_origin_s": t0 if bases == {"px4"} else None,
        "schemas": {tp.name: tp.schema_name for tp in topics.values()},
    }
    if start is not None:
        info["start_time_utc"] = start.isoformat()
    params: dict[str, float] = {}
    for name, text in metadata.get("px4_params", {}).items():
        with contextlib.suppress(ValueError, IndexError):
            params[name] = float(text.split()[-1])
    if "px4_info" in metadata:
        info["px4_info"] = metadata["px4_info"]
    return Flight(path=path, format="mcap", channels=out, topics=tinfo, params=params, info=info,
                  start_time_utc=start, duration_s=duration, warnings=warnings)


# ----------------------------------------------------------------------- handlers

_Cands = dict[str, list[_Candidate]]


def _px4_time(msgs: list, with_sample: bool = True) -> np.ndarray:
    ts = _scalar(msgs, "timestamp")
    if with_sample and _has(msgs[0], "timestamp_sample"):
        tss = _scalar(msgs, "timestamp_sample")
        ts = np.where(tss > 0, tss, ts)
    return ts * 1e-6


def _add(cands: _Cands, name: str, prio: tuple, t: np.ndarray, base: str, v: np.ndarray,
         source: str, units: str, log_s: np.ndarray) -> None:
    cands[name].append(_Candidate(prio, t, base, v, source, units, log_s))


def _h_sensor_combined(topic, msgs, log_s, cands, conv) -> None:
    t = _scalar(msgs, "timestamp") * 1e-6
    rel = _scalar(msgs, "accelerometer_timestamp_relative") \
        if _has(msgs[0], "accelerometer_timestamp_relative") else np.zeros(len(msgs))
    rel = np.where(rel == _RELATIVE_TIMESTAMP_INVALID, 0.0, rel) * 1e-6
    _add(cands, "accel", (0,), t + rel, "px4", _vec(msgs, "accelerometer_m_s2", 3),
         f"{topic}.accelerometer_m_s2[0..2]", "m/s^2", log_s)
    _add(cands, "gyro", (0,), t, "px4", _vec(msgs, "gyro_rad", 3), f"{topic}.gyro_rad[0..2]",
         "rad/s", log_s)


def _h_vehicle_attitude(topic, msgs, log_s, cands, conv) -> None:
    _add(cands, "attitude", (0,), _px4_time(msgs), "px4", _vec(msgs, "q", 4), f"{topic}.q",
         "1", log_s)


def _h_attitude_setpoint(topic, msgs, log_s, cands, conv) -> None:
    t = _px4_time(msgs)
    _add(cands, "attitude_sp", (0,), t, "px4", _vec(msgs, "q_d", 4), f"{topic}.q_d", "1", log_s)
    if _has(msgs[0], "thrust_body"):
        thr = -_vec(msgs, "thrust_body", 3)[:, 2]
        src = f"{topic}.thrust_body[2] (negated: positive up)"
    else:
        thr, src = _scalar(msgs, "thrust"), f"{topic}.thrust"
    _add(cands, "thrust_sp", (0,), t, "px4", thr, src, "normalized", log_s)


def _h_thrust_setpoint(topic, msgs, log_s, cands, conv) -> None:
    _add(cands, "thrust_cmd", (0,), _px4_time(msgs, with_sample=False), "px4",
         -_vec(msgs, "xyz", 3)[:, 2],
         f"{topic}.xyz[2] (negated: positive up)", "normalized", log_s)


def _h_local_position(topic, msgs, log_s, cands, conv) -> None:
    t = _px4_time(msgs)
    pos = np.stack([_scalar(msgs, a) for a in ("x", "y", "z")], axis=1)
    vel = np.stack([_scalar(msgs, a) for a in ("vx", "vy", "vz")], axis=1)
    _add(cands, "position", (0,), t, "px4", pos, f"{topic}.x,y,z", "m", log_s)
    _add(cands, "velocity", (0,), t, "px4", vel, f"{topic}.vx,vy,vz", "m/s", log_s)


def _h_local_position_setpoint(topic, msgs, log_s, cands, conv) -> None:
    t = _px4_time(msgs)
    pos = np.stack([_scalar(msgs, a) for a in ("x", "y", "z")], axis=1)
    vel = np.stack([_scalar(msgs, a) for a in ("vx", "vy", "vz")], axis=1)
    _add(cands, "position_sp", (1,), t, "px4", pos, f"{topic}.x,y,z", "m", log_s)
    _add(cands, "velocity_sp", (1,), t, "px4", vel, f"{topic}.vx,vy,vz", "m/s", log_s)
    _add(cands, "accel_sp", (0,), t, "px4", _vec(msgs, "acceleration", 3),
         f"{topic}.acceleration", "m/s^2", log_s)


def _h_trajectory_setpoint(topic, msgs, log_s, cands, conv) -> None:
    t = _px4_time(msgs)
    _add(cands, "position_sp", (0,), t, "px4", _vec(msgs, "position", 3), f"{topic}.position",
         "m", log_s)
    _add(cands, "velocity_sp", (0,), t, "px4", _vec(msgs, "velocity", 3), f"{topic}.velocity",
         "m/s", log_s)
    _add(cands, "accel_sp", (1,), t, "px4", _vec(msgs, "acceleration", 3),
         f"{topic}.acceleration", "m/s^2", log_s)


def _h_hover_thrust(topic, msgs, log_s, cands, conv) -> None:
    _add(cands, "hover_thrust", (0,), _px4_time(msgs), "px4", _scalar(msgs, "hover_thrust"),
         f"{topic}.hover_thrust", "normalized", log_s)


def _h_dob_status(topic, msgs, log_s, cands, conv) -> None:
    t = _px4_time(msgs)
    _add(cands, "dob_d_hat", (0,), t, "px4", _vec(msgs, "d_hat", 3), f"{topic}.d_hat", "m/s^2",
         log_s)
    _add(cands, "accel_sp_dob", (0,), t, "px4", _vec(msgs, "accel_sp_dob", 3),
         f"{topic}.accel_sp_dob", "m/s^2", log_s)
    if _has(msgs[0], "accel_sp"):
        _add(cands, "accel_sp", (2,), t, "px4", _vec(msgs, "accel_sp", 3), f"{topic}.accel_sp",
             "m/s^2", log_s)


_PX4_HANDLERS = {
    "sensor_combined": _h_sensor_combined,
    "vehicle_attitude": _h_vehicle_attitude,
    "vehicle_attitude_setpoint": _h_attitude_setpoint,
    "vehicle_thrust_setpoint": _h_thrust_setpoint,
    "vehicle_local_position": _h_local_position,
    "vehicle_local_position_setpoint": _h_local_position_setpoint,
    "trajectory_setpoint": _h_trajectory_setpoint,
    "hover_thrust_estimate": _h_hover_thrust,
    "dob_status": _h_dob_status,
}


def _header_time(msgs: list, log_s: np.ndarray, path: str = "header.stamp") -> np.ndarray:
    sec = np.array([float(_get(m, f"{path}.sec")) for m in msgs])
    nsec = np.array([float(_get(m, f"{path}.nanosec")) for m in msgs])
    t = sec + nsec * 1e-9
    return np.where(t > 0, t, log_s)


def _name_rank(topic: str, preferred: tuple[str, ...]) -> int:
    return 0 if any(topic.endswith(p) for p in preferred) else 1


def _h_imu(topic, msgs, log_s, cands, conv) -> None:
    t = _header_time(msgs, log_s)
    prio = (3, _name_rank(topic, ("imu/data",)), -len(msgs), topic)
    _add(cands, "accel", prio, t, "ros", flu_to_frd(_xyz(msgs, "linear_acceleration")),
         f"{topic}.linear_acceleration (FLU -> FRD)", "m/s^2", log_s)
    _add(cands, "gyro", prio, t, "ros", flu_to_frd(_xyz(msgs, "angular_velocity")),
         f"{topic}.angular_velocity (FLU -> FRD)", "rad/s", log_s)
    conv.add(f"{topic}: sensor_msgs/Imu converted FLU -> FRD (x, -y, -z)")
    cov0 = np.array([float(list(m.orientation_covariance)[0]) for m in msgs])
    ok = cov0 != -1.0
    if ok.any():
        q = quat_enu_flu_to_ned_frd(_quat_wxyz([m for m, k in zip(msgs, ok, strict=True) if k],
                                               "orientation"))
        _add(cands, "attitude", (3,) + prio[1:], t[ok], "ros", q,
             f"{topic}.orientation (ENU/FLU -> NED/FRD)", "1", log_s[ok])
        conv.add(f"{topic}: orientation converted ENU/FLU -> NED/FRD")


def _h_pose(topic, msgs, log_s, cands, conv) -> None:
    t = _header_time(msgs, log_s)
    prio = (4, _name_rank(topic, ("local_position/pose", "pose")), -len(msgs), topic)
    _add(cands, "position", prio, t, "ros", enu_to_ned(_xyz(msgs, "pose.position")),
         f"{topic}.pose.position (ENU -> NED)", "m", log_s)
    _add(cands, "attitude", prio, t, "ros",
         quat_enu_flu_to_ned_frd(_quat_wxyz(msgs, "pose.orientation")),
         f"{topic}.pose.orientation (ENU/FLU -> NED/FRD)", "1", log_s)
    conv.add(f"{topic}: geometry_msgs/PoseStamped converted ENU -> NED (y, x, -z), "
             "orientation ENU/FLU -> NED/FRD")


def _h_twist(topic, msgs, log_s, cands, conv) -> None:
    if "velocity_local" not in topic:  # body-frame twists are not the NED velocity
        return
    t = _header_time(msgs, log_s)
    _add(cands, "velocity", (4, 0, -len(msgs), topic), t, "ros",
         enu_to_ned(_xyz(msgs, "twist.linear")), f"{topic}.twist.linear (ENU -> NED)", "m/s",
         log_s)
    conv.add(f"{topic}: geometry_msgs/TwistStamped converted ENU -> NED (y, x, -z)")


def _h_attitude_target(topic, msgs, log_s, cands, conv) -> None:
    t = _header_time(msgs, log_s)
    mask = np.array([int(m.type_mask) for m in msgs])
    prio = (3, _name_rank(topic, ("target_attitude",)), -len(msgs), topic)
    a_ok, t_ok = (mask & 128) == 0, (mask & 64) == 0
    if a_ok.any():
        q = quat_enu_flu_to_ned_frd(_quat_wxyz(msgs, "orientation"))[a_ok]
        _add(cands, "attitude_sp", prio, t[a_ok], "ros", q,
             f"{topic}.orientation (ENU/FLU -> NED/FRD)", "1", log_s[a_ok])
    if t_ok.any():
        _add(cands, "thrust_sp", prio, t[t_ok], "ros", _scalar(msgs, "thrust")[t_ok],
             f"{topic}.thrust", "normalized", log_s[t_ok])
    conv.add(f"{topic}: mavros_msgs/AttitudeTarget orientation converted ENU/FLU -> NED/FRD")


def _h_position_target(topic, msgs, log_s, cands, conv) -> None:
    t = _header_time(msgs, log_s)
    mask = np.array([int(m.type_mask) for m in msgs])
    frame = np.array([int(m.coordinate_frame) for m in msgs])
    local = frame == 1
    if (~local).any():
        conv.add(f"{topic}: {int((~local).sum())} messages in frames "
                 f"{sorted(set(frame[~local].tolist()))} (not FRAME_LOCAL_NED) skipped")
    prio = (5, _name_rank(topic, ("target_local",)), -len(msgs), topic)
    for name, bits, fld, unit, extra in (
            ("position_sp", 7, "position", "m", 0),
            ("velocity_sp", 56, "velocity", "m/s", 0),
            ("accel_sp", 448, "acceleration_or_force", "m/s^2", 512)):
        ok = local & ((mask & (bits | extra)) == 0)
        if ok.any():
            _add(cands, name, prio, t[ok], "ros", enu_to_ned(_xyz(msgs, fld))[ok],
                 f"{topic}.{fld} (ENU -> NED)", unit, log_s[ok])
    conv.add(f"{topic}: mavros_msgs/PositionTarget converted ENU -> NED (y, x, -z)")


_ROS_HANDLERS = {
    "sensor_msgs/Imu": _h_imu,
    "geometry_msgs/PoseStamped": _h_pose,
    "geometry_msgs/TwistStamped": _h_twist,
    "mavros_msgs/AttitudeTarget": _h_attitude_target,
    "mavros_msgs/PositionTarget": _h_position_target,
}
