"""PX4 ULog importer: :func:`read_ulog` turns a ``.ulg`` file into a :class:`Flight`.

Parsing is pyulog's (``message_name_filter_list`` keeps only the topics the canonical
channels need).  So that :attr:`Flight.topics` still lists *every* topic of the log with
its message count per multi-instance, the fast path :func:`hexaid.io.ulog_scan.scan_ulog`
counts every topic as it decodes the needed ones; when it declines a file (pyulog parses
it then), :func:`hexaid.io.ulog_scan.count_topics` walks the data section's message
headers, and on anything it cannot interpret like pyulog (corruption, appended data
sections, a reused ``msg_id``) the counts come from a full pyulog parse, so the counts are
always pyulog's.

Channel sources (first one present wins; each :class:`Channel` records its
``topic.field``):

============  ===========================================================================
channel       source
============  ===========================================================================
accel         ``sensor_combined.accelerometer_m_s2`` at ``timestamp +
              accelerometer_timestamp_relative``; else ``sensor_accel`` (``x_in[0..4]``
              sub-samples when logged, see below) or ``vehicle_acceleration.xyz``,
              whichever holds more samples
gyro          ``sensor_combined.gyro_rad``; else ``sensor_gyro`` / ``vehicle_angular_velocity``
attitude      ``vehicle_attitude.q``
attitude_sp   ``vehicle_attitude_setpoint.q_d`` (rows with ``q_d_valid`` false or a
              non-unit ``q_d``: ZYX Euler ``roll_body, pitch_body, yaw_body``)
thrust_sp     ``-vehicle_attitude_setpoint.thrust_body[2]``, or the old scalar ``thrust``
thrust_cmd    ``-vehicle_thrust_setpoint.xyz[2]``, else ``actuator_controls_0.control[3]``,
              else the rate setpoint's thrust (``vehicle_rates_setpoint``)
accel_sp      ``vehicle_local_position_setpoint.acceleration`` (or ``acc_x, acc_y, acc_z``)
position      ``vehicle_local_position.x, y, z``;  velocity: ``vx, vy, vz``
position_sp   ``trajectory_setpoint.position`` (or ``x, y, z``), else
              ``vehicle_local_position_setpoint.x, y, z``; velocity_sp likewise
hover_thrust  ``hover_thrust_estimate.hover_thrust``
dob_d_hat     ``dob_status.d_hat``;  accel_sp_dob: ``dob_status.accel_sp_dob``
============  ===========================================================================

Time is seconds since the ULog header's ``start_timestamp``.  Measurements and
estimates use ``timestamp_sample`` where the topic has it (rows where it is 0 keep
``timestamp``); setpoints and commands use ``timestamp``, the time they were published.
Rows with non-finite values are dropped (with a warning).

Sub-sampled IMU messages (``sensor_accel``/``sensor_gyro`` of some high-rate PX4 builds,
``x_in[k], y_in[k], z_in[k]`` with ``int_count`` valid samples over ``integral_dt`` µs
ending at ``timestamp``): sample ``k`` of ``n`` is placed at
``timestamp - (n - 1 - k) * integral_dt / n``.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import numpy as np

from hexaid.core.rotations import norm_last
from hexaid.errors import InputError, LogFormatError, notice
from hexaid.io.flight import CHANNELS, Channel, Flight, clean_time_base, find_gaps
from hexaid.io.ulog_guard import BoundedFile
from hexaid.io.ulog_scan import Stats, TopicCounts, count_topics, stats_from_ulog, topic_infos

__all__ = ["NEEDED_TOPICS", "read_ulog"]

#: the topics the canonical channels (and the start time) are read from
NEEDED_TOPICS: tuple[str, ...] = (
    "sensor_combined",
    "sensor_accel",
    "sensor_gyro",
    "vehicle_acceleration",
    "vehicle_angular_velocity",
    "vehicle_attitude",
    "vehicle_attitude_setpoint",
    "vehicle_thrust_setpoint",
    "actuator_controls_0",
    "vehicle_rates_setpoint",
    "vehicle_local_position",
    "vehicle_local_position_setpoint",
    "trajectory_setpoint",
    "hover_thrust_estimate",
    "dob_status",
    "vehicle_gps_position",
    "sensor_gps",
)

_HEADER = b"ULog\x01\x12\x35"
_INVALID_REL_TS = 2147483647                      # sensor_combined: no accelerometer sample
_US = 1e-6


# --------------------------------------------------------------------------- parsing


def _parse(path: Path, names: list[str] | None, warnings: list[str]):
    """pyulog parse with its console output captured into ``warnings``."""
    from pyulog import ULog
    from pyulog.core import ULogException

    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out), BoundedFile(path) as fh:
            ulog = ULog(fh, message_name_filter_list=names, disable_str_exceptions=True)
    except ULogException as exc:
        raise LogFormatError(f"not a readable ULog file ({exc})", path=path) from None
    except MemoryError:
        raise LogFormatError("corrupt ULog file (implausible message sizes)", path=path) from None
    except Exception as exc:  # pyulog has no error type for a corrupt body
        msg = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise LogFormatError(f"corrupt ULog file ({msg})", path=path) from None
    for line in dict.fromkeys(out.getvalue().splitlines()):
        if line.strip():
            warnings.append(notice("reader-message", f"pyulog: {line.strip()}"))
    return ulog


def _fast_parse(path: Path, names: list[str] | None, warnings: list[str]):
    """:func:`hexaid.io.ulog_scan.scan_ulog` (pyulog's result, vectorised) or None."""
    from hexaid.io.ulog_scan import scan_ulog

    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            fast = scan_ulog(path, names)
    except Exception:  # pyulog's own parse reports it
        return None
    if fast is not None:
        for line in dict.fromkeys(out.getvalue().splitlines()):
            if line.strip():
                warnings.append(notice("reader-message", f"pyulog: {line.strip()}"))
    return fast


def _pick(ulog, name: str, instance: int, warnings: list[str], used: dict) -> dict | None:
    """The field dict of topic ``name``, instance ``instance`` (see module docstring)."""
    sets = {int(d.multi_id): d for d in ulog.data_list if d.name == name}
    if not sets:
        return None
    if any("timestamp" not in d.data for d in sets.values()):
        warnings.append(notice("channel-omitted",
                               f"{name}: its format has no timestamp field (damaged file?); not used"))
        return None
    if len(sets) == 1:
        mid = next(iter(sets))
    elif instance in sets:
        mid = instance
    else:
        mid = min(sets)
        warnings.append(notice("source-chosen", f"{name}: no instance {instance}; used instance {mid}"))
    if len(sets) > 1 and name not in used:
        others = ", ".join(str(k) for k in sorted(sets) if k != mid)
        warnings.append(notice("source-chosen",
                               f"{name}: used instance {mid}; the log also has instance(s) {others} "
                               f"(instance=N / --instance N selects another)"))
    used[name] = mid
    return sets[mid].data


def _has(d: dict, *names: str) -> bool:
    return all(n in d for n in names)


def _vec(d: dict, base: str, k: int) -> np.ndarray:
    return _cols(d, tuple(f"{base}[{i}]" for i in range(k)))


def _cols(d: dict, names: tuple[str, ...]) -> np.ndarray:
    """The fields ``names`` of ``d`` as the columns of one float64 array (each converted
    straight into its column: the values of ``np.stack([d[n].astype(float)...], 1)``)."""
    out = np.empty((len(d[names[0]]), len(names)))
    for i, n in enumerate(names):
        out[:, i] = d[n]
    return out


def _times(d: dict, start_us: int, sample: bool) -> np.ndarray:
    ts = d["timestamp"].astype(np.int64)
    if sample and "timestamp_sample" in d:
        s = d["timestamp_sample"].astype(np.int64)
        ts = np.where(s > 0, s, ts)
    return (ts - np.int64(start_us)).astype(np.float64) * _US


@dataclass
class _Ctx:
    ulog: Any
    start_us: int
    instance: int
    warnings: list[str]
    channels: dict[str, Channel] = field(default_factory=dict)
    used: dict[str, int] = field(default_factory=dict)
    #: entries for ``Flight.info`` found while reading the channels
    extra: dict[str, Any] = field(default_factory=dict)

    def topic(self, name: str) -> dict | None:
        return _pick(self.ulog, name, self.instance, self.warnings, self.used)

    def add(self, name: str, t_s: np.ndarray, values: np.ndarray, source: str) -> bool:
        t_s, values = clean_time_base(name, t_s, values, self.warnings)
        if t_s.size == 0:
            self.warnings.append(notice("channel-omitted",
                                        f"{name}: {source} holds no valid samples; channel omitted"))
            return False
        find_gaps(name, t_s, self.warnings)
        self.channels[name] = Channel(name, t_s, values, source, CHANNELS[name][1])
        return True


# --------------------------------------------------------------------------- channels


def _imu_subsamples(d: dict, start_us: int, names: tuple[str, str, str]
                    ) -> tuple[np.ndarray, np.ndarray, int] | None:
    """Unpack ``x_in[k], y_in[k], z_in[k]`` sub-samples (see module docstring)."""
    k_max = 0
    while f"{names[0]}[{k_max}]" in d:
        k_max += 1
    if k_max == 0 or not _has(d, "int_count", "integral_dt"):
        return None
    n = np.clip(d["int_count"].astype(np.int64), 0, k_max)
    ts = d["timestamp"].astype(np.int64) - np.int64(start_us)
    dt = d["integral_dt"].astype(np.float64)
    k = np.arange(k_max)
    valid = k[None, :] < n[:, None]
    nn = np.maximum(n, 1)[:, None].astype(np.float64)
    t_us = ts[:, None] - (nn - 1 - k[None, :]) * dt[:, None] / nn
    vals = np.stack([np.stack([d[f"{c}[{i}]"].astype(np.float64) for i in k], axis=1)
                     for c in names], axis=2)            # (rows, k, 3)
    return t_us[valid] * _US, vals[valid], k_max


def _imu(ctx: _Ctx, channel: str) -> None:
    """accel or gyro (see module docstring for the order of sources)."""
    sc = ctx.topic("sensor_combined")
    if channel == "accel":
        fld, raw_topic, vtopic = "accelerometer_m_s2", "sensor_accel", "vehicle_acceleration"
    else:
        fld, raw_topic, vtopic = "gyro_rad", "sensor_gyro", "vehicle_angular_velocity"
    if sc is not None and f"{fld}[0]" in sc:
        t = _times(sc, ctx.start_us, False)
        v = _vec(sc, fld, 3)
        if channel == "accel" and "accelerometer_timestamp_relative" in sc:
            rel = sc["accelerometer_timestamp_relative"].astype(np.int64)
            ok = rel != _INVALID_REL_TS
            if not ok.all():
                ctx.warnings.append(notice("samples-dropped",
                                           f"accel: {int((~ok).sum())} sensor_combined rows without "
                                           "an accelerometer sample dropped"))
            t, v = t[ok] + rel[ok] * _US, v[ok]
            src = f"sensor_combined.{fld}[0..2] @ timestamp+accelerometer_timestamp_relative"
        else:
            src = f"sensor_combined.{fld}[0..2]"
        if ctx.add(channel, t, v, src):
            if channel == "gyro" and "gyro_integral_dt" in sc:
                # the IMU integrator's interval: the logged gyro is the mean over it, stamped
                # at its end (0: not integrated, a point sample); µs (uint32), or s in the
                # float field of older PX4 versions
                dt = float(np.median(sc["gyro_integral_dt"]))
                ctx.extra["gyro_integral_dt_s"] = dt if dt < 1.0 else dt * 1e-6
            return
    candidates: list[tuple[int, Callable[[], bool]]] = []
    raw = ctx.topic(raw_topic)
    if raw is not None:
        sub = _imu_subsamples(raw, ctx.start_us, ("x_in", "y_in", "z_in"))
        if sub is not None:
            candidates.append((sub[0].size, lambda: ctx.add(
                channel, sub[0], sub[1],
                f"{raw_topic}.x_in/y_in/z_in[0..{sub[2] - 1}] sub-samples")))
        elif _has(raw, "x", "y", "z"):
            candidates.append((raw["x"].size, lambda: ctx.add(
                channel, _times(raw, ctx.start_us, True), _cols(raw, ("x", "y", "z")),
                f"{raw_topic}.x/y/z")))
    vt = ctx.topic(vtopic)
    if vt is not None and "xyz[0]" in vt:
        candidates.append((vt["xyz[0]"].size, lambda: ctx.add(
            channel, _times(vt, ctx.start_us, True), _vec(vt, "xyz", 3), f"{vtopic}.xyz[0..2]")))
    for _n, make in sorted(candidates, key=lambda c: -c[0]):
        if make():
            return


def _attitude_sp(ctx: _Ctx) -> None:
    d = ctx.topic("vehicle_attitude_setpoint")
    if d is None:
        return
    from hexaid.core.rotations import euler_to_quat

    t = _times(d, ctx.start_us, False)
    has_q = "q_d[0]" in d
    has_e = _has(d, "roll_body", "pitch_body", "yaw_body")
    q = _vec(d, "q_d", 4) if has_q else np.full((t.size, 4), np.nan)
    ok = np.zeros(t.size, bool)
    if has_q:
        ok = np.abs(norm_last(q) - 1.0) < 0.1
        if "q_d_valid" in d:
            ok &= d["q_d_valid"].astype(bool)
    if has_e and not ok.all():
        e = _cols(d, ("roll_body", "pitch_body", "yaw_body"))
        q = np.where(ok[:, None], q, euler_to_quat(e))
        src = ("vehicle_attitude_setpoint.roll_body/pitch_body/yaw_body (ZYX Euler -> q)"
               if not ok.any() else "vehicle_attitude_setpoint.q_d[0..3] (roll_body/"
               "pitch_body/yaw_body where q_d is invalid)")
    elif has_q:
        src = "vehicle_attitude_setpoint.q_d[0..3]"
    else:
        return
    ctx.add("attitude_sp", t, q, src)


def _thrust_sp(ctx: _Ctx) -> None:
    d = ctx.topic("vehicle_attitude_setpoint")
    if d is None:
        return
    t = _times(d, ctx.start_us, False)
    if "thrust_body[2]" in d:
        ctx.add("thrust_sp", t, -d["thrust_body[2]"].astype(np.float64),
                "-vehicle_attitude_setpoint.thrust_body[2]")
    elif "thrust" in d:
        ctx.add("thrust_sp", t, d["thrust"].astype(np.float64), "vehicle_attitude_setpoint.thrust")


def _thrust_cmd(ctx: _Ctx) -> None:
    d = ctx.topic("vehicle_thrust_setpoint")
    if d is not None and "xyz[2]" in d and ctx.add(
            "thrust_cmd", _times(d, ctx.start_us, False), -d["xyz[2]"].astype(np.float64),
            "-vehicle_thrust_setpoint.xyz[2]"):
        return
    d = ctx.topic("actuator_controls_0")
    if d is not None and "control[3]" in d and ctx.add(
            "thrust_cmd", _times(d, ctx.start_us, False), d["control[3]"].astype(np.float64),
            "actuator_controls_0.control[3]"):
        return
    d = ctx.topic("vehicle_rates_setpoint")
    if d is not None:
        t = _times(d, ctx.start_us, False)
        if "thrust_body[2]" in d:
            ctx.add("thrust_cmd", t, -d["thrust_body[2]"].astype(np.float64),
                    "-vehicle_rates_setpoint.thrust_body[2]")
        elif "thrust" in d:
            ctx.add("thrust_cmd", t, d["thrust"].astype(np.float64),
                    "vehicle_rates_setpoint.thrust")


def _vector3(ctx: _Ctx, channel: str, options: list[tuple[str, tuple[str, ...], bool]]) -> None:
    """First (topic, fields, use timestamp_sample) option with valid samples."""
    for topic, fields, sample in options:
        d = ctx.topic(topic)
        if d is None:
            continue
        if len(fields) == 1:
            if f"{fields[0]}[0]" not in d:
                continue
            v, src = _vec(d, fields[0], 3), f"{topic}.{fields[0]}[0..2]"
        else:
            if not _has(d, *fields):
                continue
            v, src = _cols(d, fields), f"{topic}.{'/'.join(fields)}"
        if ctx.add(channel, _times(d, ctx.start_us, sample), v, src):
            return


def _scalar(ctx: _Ctx, channel: str, topic: str, fld: str, sample: bool) -> None:
    d = ctx.topic(topic)
    if d is not None and fld in d:
        ctx.add(channel, _times(d, ctx.start_us, sample), d[fld].astype(np.float64),
                f"{topic}.{fld}")


def _attitude(ctx: _Ctx) -> None:
    d = ctx.topic("vehicle_attitude")
    if d is not None and "q[0]" in d:
        q = _vec(d, "q", 4)
        ok = np.abs(norm_last(q) - 1.0) < 0.1
        t = _times(d, ctx.start_us, True)
        if not ok.all():
            ctx.warnings.append(notice("samples-dropped",
                                       f"attitude: dropped {int((~ok).sum())} non-unit quaternions"))
            t, q = t[ok], q[ok]     # (else the arrays as they are: the same values)
        ctx.add("attitude", t, q, "vehicle_attitude.q[0..3]")


#: the channel extractors in order, each with the topics it may read
_STEPS: list[tuple[Callable[[_Ctx], None], tuple[str, ...]]] = [
    (lambda c: _imu(c, "accel"), ("sensor_combined", "sensor_accel", "vehicle_acceleration")),
    (lambda c: _imu(c, "gyro"), ("sensor_combined", "sensor_gyro", "vehicle_angular_velocity")),
    (_attitude, ("vehicle_attitude",)),
    (_attitude_sp, ("vehicle_attitude_setpoint",)),
    (_thrust_sp, ("vehicle_attitude_setpoint",)),
    (_thrust_cmd, ("vehicle_thrust_setpoint", "actuator_controls_0", "vehicle_rates_setpoint")),
    (lambda c: _vector3(c, "rates_sp", [("vehicle_rates_setpoint", ("roll", "pitch", "yaw"), False)]),
     ("vehicle_rates_setpoint",)),
    (lambda c: _vector3(c, "accel_sp", [
        ("vehicle_local_position_setpoint", ("acceleration",), False),
        ("vehicle_local_position_setpoint", ("acc_x", "acc_y", "acc_z"), False)]),
     ("vehicle_local_position_setpoint",)),
    (lambda c: _vector3(c, "position", [("vehicle_local_position", ("x", "y", "z"), True)]),
     ("vehicle_local_position",)),
    (lambda c: _vector3(c, "velocity", [("vehicle_local_position", ("vx", "vy", "vz"), True)]),
     ("vehicle_local_position",)),
    (lambda c: _vector3(c, "position_sp", [
        ("trajectory_setpoint", ("position",), False),
        ("trajectory_setpoint", ("x", "y", "z"), False),
        ("vehicle_local_position_setpoint", ("x", "y", "z"), False)]),
     ("trajectory_setpoint", "vehicle_local_position_setpoint")),
    (lambda c: _vector3(c, "velocity_sp", [
        ("trajectory_setpoint", ("velocity",), False),
        ("trajectory_setpoint", ("vx", "vy", "vz"), False),
        ("vehicle_local_position_setpoint", ("vx", "vy", "vz"), False)]),
     ("trajectory_setpoint", "vehicle_local_position_setpoint")),
    (lambda c: _scalar(c, "hover_thrust", "hover_thrust_estimate", "hover_thrust", True),
     ("hover_thrust_estimate",)),
    (lambda c: _vector3(c, "dob_d_hat", [("dob_status", ("d_hat",), False)]), ("dob_status",)),
    (lambda c: _vector3(c, "accel_sp_dob", [("dob_status", ("accel_sp_dob",), False)]),
     ("dob_status",)),
]


def _extract(ctx: _Ctx, release: bool = False) -> None:
    """Build every channel.  With ``release``, a topic's decoded arrays are dropped after
    the last extractor that reads it (the raw records and the float64 channels then do
    not all coexist: the import's peak memory stays near the channels' size)."""
    last_use = {t: k for k, (_f, topics) in enumerate(_STEPS) for t in topics}
    for k, (step, _topics) in enumerate(_STEPS):
        step(ctx)
        if release:
            done = {t for t, j in last_use.items() if j == k}
            for d in ctx.ulog.data_list:
                if d.name in done:
                    d.data = {}


def _start_time_utc(ulog, start_us: int) -> datetime | None:
    """Wall-clock time of the log start from the GPS ``time_utc_usec`` (median over fixes)."""
    for name in ("vehicle_gps_position", "sensor_gps"):
        for d in (x.data for x in ulog.data_list if x.name == name):
            if "time_utc_usec" not in d:
                continue
            utc = d["time_utc_usec"].astype(np.int64)
            ok = utc > 978_307_200_000_000  # after 2001-01-01
            if not ok.any():
                continue
            rel_us = _times(d, start_us, True)[ok] / _US
            start_s = float(np.median(utc[ok] - rel_us)) * _US
            if not 978_307_200.0 < start_s < 4_102_444_800.0:  # 2001 .. 2100
                continue
            return datetime.fromtimestamp(start_s, tz=timezone.utc)
    return None


def _plain(value: Any) -> Any:
    if isinstance(value, (bytes, bytearray)):
        return bytes(value).hex()
    if isinstance(value, np.generic):
        return value.item()
    return value


# --------------------------------------------------------------------------- entry point


def read_ulog(path: str | Path, instance: int = 0, all_topics: bool = False) -> Flight:
    """Read a PX4 ULog file into a :class:`Flight`.

    Parameters
    ----------
    path : str or Path
        The ``.ulg`` file.
    instance : int
        Multi-instance index used for topics logged in several instances (e.g.
        ``vehicle_thrust_setpoint`` of a VTOL); a warning names the other instances.
    all_topics : bool
        Parse every topic with pyulog (counts then come straight from it) and keep the raw
        field arrays in ``flight.info["raw_topics"][topic][multi_id][field]``.

    Returns
    -------
    Flight
        ``format="ulog"``, canonical channels (t_s [s since the ULog start], SI, NED/FRD),
        ``topics`` for every topic of the log, initial ``params``, ``info`` (pyulog's
        ``msg_info_dict`` plus ``start_timestamp_us``, ``dropouts``, ``changed_parameters``,
        ``logged_messages``, ``instances_used``), ``start_time_utc`` from GPS time when
        logged, ``duration_s`` = last data timestamp - start [s], import ``warnings``.

    Raises
    ------
    LogFormatError
        Not a ULog file, or no data can be read from it.

    Examples
    --------
    >>> fl = read_ulog("flight.ulg")                         # doctest: +SKIP
    >>> fl.channel("accel").values.shape                     # doctest: +SKIP
    (17070, 3)
    """
    path = Path(path)
    warnings: list[str] = []
    names = None if all_topics else list(NEEDED_TOPICS)
    fast = _fast_parse(path, names, warnings)  # vectorised; None -> pyulog's own parse
    ulog = fast.ulog if fast is not None else _parse(path, names, warnings)
    start_us = int(ulog.start_timestamp)
    scan, stats = _topic_stats(path, ulog, fast, all_topics)
    have = sorted({int(m) for (_n, m) in stats})
    if int(instance) not in have:
        raise InputError(f"instance {instance} does not exist in this log (its multi-instance "
                         f"topics have instance(s) {', '.join(map(str, have))})", path=path)
    if ulog.file_corruption:
        warnings.insert(0, notice("file-corrupt", "file is corrupt: pyulog skipped unreadable "
                                  "bytes; samples and counts may be incomplete"))
    if scan is not None and scan.truncated_at is not None:
        warnings.insert(0, notice("file-truncated", f"file is truncated: the message at byte "
                                  f"{scan.truncated_at} runs past the end ({scan.file_size} "
                                  "bytes); data before it imported"))

    if fast is not None:
        fast.arrays.clear()          # views of the records: they are freed topic by topic
    ctx = _Ctx(ulog=ulog, start_us=start_us, instance=int(instance), warnings=warnings)
    with np.errstate(all="ignore"):  # damaged values become non-finite rows, dropped with a note
        _extract(ctx, release=not all_topics)

    last_us = max(max(s[2] for s in stats.values()), start_us)
    duration_s = (last_us - start_us) * _US
    _coverage_warning(ctx, stats, start_us, duration_s)
    info = _ulog_info(ulog, start_us, ctx)
    info["topic_counts_from"] = ("pyulog" if (all_topics or scan is None) else
                                 "vectorised scan" if fast is not None else "header scan")
    if all_topics:
        raw: dict[str, dict[int, dict[str, np.ndarray]]] = {}
        for d in ulog.data_list:
            raw.setdefault(d.name, {})[int(d.multi_id)] = dict(d.data)
        info["raw_topics"] = raw

    return Flight(
        path=path,
        format="ulog",
        channels=ctx.channels,
        topics=topic_infos(stats),
        params={k: _plain(v) for k, v in ulog.initial_parameters.items()},
        info=info,
        start_time_utc=_start_time_utc(ulog, start_us),
        duration_s=float(duration_s),
        warnings=warnings,
    )


def _topic_stats(path: Path, ulog, fast, all_topics: bool) -> tuple[TopicCounts | None, Stats]:
    """The header counts (from the fast scan, else a header walk; None for a corrupt file)
    and the per-topic :data:`Stats` (from pyulog when every topic was parsed or the walk
    declined); no data message at all is a :class:`LogFormatError`."""
    scan = None
    if fast is not None:
        scan = TopicCounts(fast.stats, fast.truncated_at, fast.file_size)
    elif not ulog.file_corruption:
        scan = count_topics(path, ulog.message_formats)
    if all_topics:
        stats = stats_from_ulog(ulog)
    elif scan is not None:
        stats = scan.stats
    else:
        stats = stats_from_ulog(_parse(path, None, []))
    if not stats:
        raise LogFormatError("ULog file holds no data messages (cut after the header?)",
                             path=path)
    return scan, stats


def _coverage_warning(ctx: _Ctx, stats: Stats, start_us: int, duration_s: float) -> None:
    """Warn (in ``ctx.warnings``) when the channels end long before the log's last
    timestamp [s], or when no canonical channel was found."""
    if ctx.channels:
        ch_end = max(float(c.t_s[-1]) for c in ctx.channels.values())
        if duration_s > 10.0 and ch_end < 0.5 * duration_s:
            late = sorted({n for (n, _m), s in stats.items()
                           if (s[2] - start_us) * _US > ch_end + 1.0})
            ctx.warnings.append(notice("implausible-timestamps",
                                       f"the channels end at t={ch_end:.1f} s but the log's last "
                                       f"timestamp is t={duration_s:.1f} s (outlying timestamps in: "
                                       f"{', '.join(late)})"))
    else:
        ctx.warnings.append(notice("no-channel", "no canonical channel found in this log (topics: "
                                   f"{', '.join(sorted({n for n, _ in stats}))})"))


def _ulog_info(ulog, start_us: int, ctx: _Ctx) -> dict[str, Any]:
    """``Flight.info``: pyulog's ``msg_info_dict`` plus the start [µs], dropouts,
    changed parameters and logged messages (times [s since the start]) and the instances
    used; a warning (in ``ctx.warnings``) sums the logger dropouts."""
    drops = [((int(d.timestamp) - start_us) * _US, d.duration * 1e-3) for d in ulog.dropouts]
    if drops:
        total = sum(d for _t, d in drops)
        worst = max(drops, key=lambda x: x[1])
        ctx.warnings.append(notice("logger-dropouts", f"logger dropouts: {len(drops)} totalling "
                                   f"{total * 1e3:.0f} ms (longest {worst[1] * 1e3:.0f} ms at "
                                   f"t={worst[0]:.2f} s)", seconds=worst[0]))
    info: dict[str, Any] = {k: _plain(v) for k, v in ulog.msg_info_dict.items()}
    info.setdefault("sys_name", None)
    info.setdefault("ver_sw", None)
    info["start_timestamp_us"] = start_us
    info["dropouts"] = drops
    info["changed_parameters"] = [((int(t) - start_us) * _US, k, _plain(v))
                                  for t, k, v in ulog.changed_parameters]
    info["logged_messages"] = [((int(m.timestamp) - start_us) * _US, m.log_level_str(),
                                m.message) for m in ulog.logged_messages]
    info["instances_used"] = dict(ctx.used)
    info.update(ctx.extra)
    return info
