"""ROS 2 MCAP recordings (PX4 uXRCE-DDS topics, sensor_msgs / geometry_msgs, MAVROS) -> Flight.

The file is read with ``mcap`` (records, chunks) and decoded with ``mcap_ros2.decoder``
from the schemas embedded in the file (no ROS install).  This module maps topics onto the
canonical channels of :mod:`hexaid.io.flight`, through one small handler per message type
(:mod:`hexaid.io.mcap_topics`).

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

from hexaid.errors import InputError, LogFormatError, notice
from hexaid.io.flight import Channel, Flight, TopicInfo, clean_time_base, find_gaps, topic_rate_hz
from hexaid.io.mcap_topics import PX4_HANDLERS, ROS_HANDLERS, Candidate, has_field
from hexaid.io.timecheck import utc_from_epoch

__all__ = ["read_mcap"]

_PX4_RE = re.compile(r"(?:^|/)fmu/out/([a-z0-9_]+?)(?:_v\d+)?$")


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
                            warnings.append(notice(
                                "bad-chunks", f"a chunk ({rec.message_start_time * 1e-9:.3f}-"
                                f"{rec.message_end_time * 1e-9:.3f} s log time) "
                                f"skipped: {type(exc).__name__}: {exc}"))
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
            warnings.append(notice("reading-stopped", f"file damaged or cut short "
                                   f"({type(exc).__name__}: {exc}); {n} messages read before "
                                   "that were imported"))
    if bad_chunks > 3:
        warnings.append(notice("bad-chunks", f"{bad_chunks} damaged chunks skipped in total"))
    return schemas, channels, msgs, profile, metadata


def _decoder(topic: _Topic, schema, warnings: list[str]) -> Callable[[bytes], Any] | None:
    from mcap_ros2.decoder import DecoderFactory

    if topic.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
        enc = topic.message_encoding
        senc = schema.encoding if schema is not None else "none"
        warnings.append(notice("topic-undecodable",
                               f"{topic.name}: message encoding '{enc}' with schema encoding "
                               f"'{senc}' ({topic.schema_name or 'no schema'}) cannot be decoded "
                               "(only ros2msg/CDR); topic not imported"))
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
        warnings.append(notice("topic-undecodable",
                               f"{topic.name}: schema {topic.schema_name} cannot be decoded "
                               f"({type(exc).__name__}: {msg}); topic not imported"))
        return None
    return dec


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
    topics = _group_topics(schemas, channels, msgs)
    cands, conversions, px4_first_s = _decode_topics(topics, schemas, channels, warnings)
    for c in sorted(conversions):
        warnings.append(c)
    chosen = _choose(cands)
    bases, t_abs, t0, start = _one_clock(chosen, topics, px4_first_s, warnings)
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


def _group_topics(schemas: dict, channels: dict, msgs: dict) -> dict[str, _Topic]:
    """The MCAP channels grouped by topic name (channel id order), with their messages'
    log times [ns] and raw payloads."""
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
    return topics


def _decode_topics(topics: dict[str, _Topic], schemas: dict, channels: dict, warnings: list[str]
                   ) -> tuple[dict[str, list[Candidate]], set[str], list[float]]:
    """Decode every topic a handler knows (PX4 uORB bridge names, then ROS schemas).

    Returns
    -------
    cands : dict[str, list of Candidate]
        Canonical channel -> the candidates the handlers offered.
    conversions : set of str
        Notes on the unit or frame conversions made.
    px4_first_s : list of float [s]
        Earliest PX4 ``timestamp`` of each PX4 topic (boot clock).
    """
    cands: dict[str, list[Candidate]] = defaultdict(list)
    conversions: set[str] = set()
    px4_first_s: list[float] = []
    for tp in topics.values():
        if not tp.data:
            continue
        dec = _decoder(tp, schemas.get(channels[tp.channel_ids[0]].schema_id), warnings)
        if dec is None:
            continue
        px4 = _PX4_RE.search(tp.name)
        if px4 and px4.group(1) in PX4_HANDLERS:
            handler = PX4_HANDLERS[px4.group(1)]
        else:
            handler = ROS_HANDLERS.get(tp.schema_name.replace("/msg/", "/"))
        if handler is None:
            continue
        decoded, log_s = _decode_messages(tp, dec, warnings)
        if not decoded:
            continue
        if px4 and has_field(decoded[0], "timestamp"):
            px4_first_s.append(min(float(m.timestamp) for m in decoded) * 1e-6)
        try:
            handler(tp.name, decoded, np.asarray(log_s), cands, conversions)
        except (AttributeError, TypeError, ValueError) as exc:
            warnings.append(notice("topic-undecodable",
                                   f"{tp.name}: {tp.schema_name} lacks the expected fields "
                                   f"({type(exc).__name__}: {exc}); topic not imported"))
    return cands, conversions, px4_first_s


def _decode_messages(tp: _Topic, dec: Callable, warnings: list[str]) -> tuple[list, list[float]]:
    """The topic's messages decoded in log-time order, and their log times [s]; the
    messages that fail to decode are skipped with a warning."""
    decoded, log_s, failed = [], [], 0
    order = np.argsort(np.asarray(tp.log_ns), kind="stable")
    for i in order:
        try:
            decoded.append(dec(tp.data[i]))
            log_s.append(tp.log_ns[i] * 1e-9)
        except Exception:
            failed += 1
    if failed:
        warnings.append(notice("samples-dropped",
                               f"{tp.name}: {failed} of {len(tp.data)} messages could not be "
                               "decoded and were skipped"))
    return decoded, log_s


def _choose(cands: dict[str, list[Candidate]]) -> dict[str, Candidate]:
    """Per channel the candidate of best (lowest) priority with a finite value."""
    chosen: dict[str, Candidate] = {}
    for name, lst in cands.items():
        for cand in sorted(lst, key=lambda c: c.priority):
            v = cand.values
            fin = np.isfinite(v) if v.ndim == 1 else np.all(np.isfinite(v), axis=1)
            if fin.any():
                chosen[name] = cand
                break
    return chosen


def _one_clock(chosen: dict[str, Candidate], topics: dict[str, _Topic], px4_first_s: list[float],
               warnings: list[str]) -> tuple[set[str], dict[str, np.ndarray], float, Any]:
    """One clock for all channels.

    Returns
    -------
    bases : set of str
        The clocks of the chosen channels (``px4`` boot clock, ``ros`` log clock).
    t_abs : dict[str, ndarray] [s]
        Channel -> sample times on the common clock (PX4 moved onto the log clock by the
        median offset when both are present, with a warning).
    t0 : float [s]
        The origin: the earliest sample (for a PX4-only file the earliest ``timestamp``).
    start : datetime or None
        The start in UTC.
    """
    bases = {c.base for c in chosen.values()}
    offset_s = 0.0
    if bases == {"px4", "ros"}:
        d = np.concatenate([c.log_s - c.t_native_s for c in chosen.values() if c.base == "px4"])
        offset_s = float(np.median(d))
        warnings.append(notice("clock-converted",
                               "PX4 boot-clock and ROS-clock topics are mixed: PX4 timestamps moved "
                               f"onto the log clock by the median offset {offset_s:.6f} s"))
    t_abs = {n: c.t_native_s + (offset_s if c.base == "px4" and "ros" in bases else 0.0)
             for n, c in chosen.items()}
    t0 = min((float(np.nanmin(t)) for t in t_abs.values() if t.size), default=0.0)
    if bases == {"px4"} and px4_first_s:
        t0 = min(px4_first_s)   # as a ULog's start: the earliest ``timestamp``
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
    return bases, t_abs, t0, start
