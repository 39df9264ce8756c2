"""Write a :class:`~hexaid.sim.px4_topics.TopicLog` as a MAVLink v2 telemetry log (``.tlog``).

A tlog is what a ground station (QGroundControl, MAVProxy) records: each record is an
8-byte big-endian receive time [µs since the Unix epoch] followed by one MAVLink frame.
The frames are packed by pymavlink's generated ``common`` dialect (MAVLink 2, CRC and
sequence numbers included) as system 1, component 1.  The receive time of a message is
``start_time_utc_us + timestamp + link_latency_us``, with ``timestamp`` the source topic's
[µs since boot].  Records are in receive-time order (ties: the order of :data:`TLOG_MAP`).

What PX4 streams, mapped from the simulator's uORB topics (:data:`TLOG_MAP`):

==========================  =============================================================
MAVLink message             source
==========================  =============================================================
HEARTBEAT (1 Hz)            MAV_TYPE_HEXAROTOR, MAV_AUTOPILOT_PX4, armed, PX4 POSCTL mode
PARAM_VALUE                 each ``TopicLog.params`` entry once, at the first timestamp
HIGHRES_IMU                 sensor_combined (``time_usec`` = accelerometer sample time)
ATTITUDE_QUATERNION         vehicle_attitude ``q`` (w, x, y, z); body rates from the latest
                            vehicle_angular_velocity ``xyz`` (else sensor_combined gyro)
                            sample at or before the attitude
ATTITUDE_TARGET             vehicle_attitude_setpoint: ``q_d`` (old generation: ``q_d`` if
                            ``q_d_valid`` else from the Euler angles), thrust
                            ``-thrust_body[2]`` (old generation: ``thrust``); body rates
                            from the latest vehicle_rates_setpoint at or before it (rates
                            flagged ignored when the log has none)
LOCAL_POSITION_NED          vehicle_local_position
POSITION_TARGET_LOCAL_NED   vehicle_local_position_setpoint (NaN entries flagged ignored)
DEBUG_VECT "DOB_DHAT"       dob_status ``d_hat`` [m/s², NED]
DEBUG_VECT "DOB_ACMD"       dob_status ``accel_sp_dob`` [m/s², NED]
==========================  =============================================================

``time_boot_ms`` is the topic timestamp rounded to the nearest millisecond.  Like PX4
(``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``), an int32 parameter is sent with its
four bytes copied into ``param_value`` (``param_type`` MAV_PARAM_TYPE_INT32); decode it
with ``struct.unpack("<i", struct.pack("<f", param_value))``.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from hexaid.core.rotations import euler_to_quat
from hexaid.errors import InputError
from hexaid.io.atomic import atomic_write_bytes
from hexaid.sim.px4_topics import TopicLog
from hexaid.sim.write_ulog import _check_timestamps

__all__ = ["TLOG_MAP", "PX4_MAIN_MODE_POSCTL", "tlog_bytes", "write_tlog"]

#: MAVLink message -> source topic, in the order used to break receive-time ties
TLOG_MAP: dict[str, str] = {
    "HEARTBEAT": "",
    "PARAM_VALUE": "",
    "HIGHRES_IMU": "sensor_combined",
    "ATTITUDE_QUATERNION": "vehicle_attitude",
    "ATTITUDE_TARGET": "vehicle_attitude_setpoint",
    "LOCAL_POSITION_NED": "vehicle_local_position",
    "POSITION_TARGET_LOCAL_NED": "vehicle_local_position_setpoint",
    "DEBUG_VECT": "dob_status",
}

#: PX4 main mode "position control", as HEARTBEAT.custom_mode carries it (main mode << 16)
PX4_MAIN_MODE_POSCTL = 3

_HEARTBEAT_PERIOD_US = 1_000_000
# HIGHRES_IMU.fields_updated: xacc..zacc and xgyro..zgyro (bits 0-5)
_HIGHRES_IMU_ACC_GYRO = 0b111111
_ATT_TARGET_IGNORE_RATES = (mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                            | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                            | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
# POSITION_TARGET_LOCAL_NED fields in the order of the ignore bits of POSITION_TARGET_TYPEMASK
_POS_TARGET_IGNORE = [
    (1, "x"), (2, "y"), (4, "z"), (8, "vx"), (16, "vy"), (32, "vz"),
    (64, "ax"), (128, "ay"), (256, "az"), (1024, "yaw"), (2048, "yawspeed"),
]

_Builder = Callable[[int], "mavlink2.MAVLink_message"]


def _time_boot_ms(timestamp_us: np.ndarray) -> list[int]:
    """µs since boot -> ms since boot, rounded to nearest, as Python ints."""
    return ((np.asarray(timestamp_us, dtype=np.int64) + 500) // 1000).tolist()


def _column(fields: dict[str, np.ndarray], topic: str, name: str) -> np.ndarray:
    if name not in fields:
        raise InputError(f"topic {topic!r}: field {name!r} is missing (needed for the tlog)")
    return np.asarray(fields[name])


def _highres_imu(fields: dict[str, np.ndarray]) -> _Builder:
    get = lambda name: _column(fields, "sensor_combined", name)  # noqa: E731
    rel = fields.get("accelerometer_timestamp_relative")
    stamp = get("timestamp").astype(np.int64)
    time_usec = (stamp + (0 if rel is None else np.asarray(rel, dtype=np.int64))).tolist()
    acc = get("accelerometer_m_s2").astype(np.float32).tolist()
    gyro = get("gyro_rad").astype(np.float32).tolist()

    def build(i: int) -> mavlink2.MAVLink_message:
        a, w = acc[i], gyro[i]
        return mavlink2.MAVLink_highres_imu_message(
            time_usec[i], a[0], a[1], a[2], w[0], w[1], w[2],
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, _HIGHRES_IMU_ACC_GYRO, 0)
    return build


def _latest(stamp: np.ndarray, source_stamp: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The latest ``values`` row at or before each of ``stamp`` (zeros before the first)."""
    out = np.zeros((len(stamp), values.shape[1]), dtype=np.float32)
    if len(source_stamp):
        k = np.searchsorted(np.asarray(source_stamp), stamp, side="right") - 1
        have = k >= 0
        out[have] = np.asarray(values, dtype=np.float32)[k[have]]
    return out


def _attitude_quaternion(fields: dict[str, np.ndarray],
                         imu: dict[str, np.ndarray] | None,
                         rates_topic: dict[str, np.ndarray] | None = None) -> _Builder:
    get = lambda name: _column(fields, "vehicle_attitude", name)  # noqa: E731
    stamp = get("timestamp")
    ms = _time_boot_ms(stamp)
    q = get("q").astype(np.float32).tolist()
    if rates_topic is not None:
        rates = _latest(stamp, rates_topic["timestamp"], np.asarray(rates_topic["xyz"]))
    elif imu is not None:
        rates = _latest(stamp, imu["timestamp"], np.asarray(imu["gyro_rad"]))
    else:
        rates = np.zeros((len(stamp), 3), dtype=np.float32)
    rate_list = rates.tolist()

    def build(i: int) -> mavlink2.MAVLink_message:
        qi, w = q[i], rate_list[i]
        return mavlink2.MAVLink_attitude_quaternion_message(
            ms[i], qi[0], qi[1], qi[2], qi[3], w[0], w[1], w[2], (0.0, 0.0, 0.0, 0.0))
    return build


def _attitude_target(fields: dict[str, np.ndarray],
                     rates_sp: dict[str, np.ndarray] | None = None) -> _Builder:
    topic = "vehicle_attitude_setpoint"
    get = lambda name: _column(fields, topic, name)  # noqa: E731
    ms = _time_boot_ms(get("timestamp"))
    q = get("q_d").astype(np.float64)
    if "thrust_body" in fields:                       # v1.12+ generation
        thrust = -get("thrust_body")[:, 2].astype(np.float32)
    else:                                             # old generation: Euler + scalar thrust
        thrust = get("thrust").astype(np.float32)
        valid = np.asarray(fields.get("q_d_valid", np.zeros(len(q), bool)), dtype=bool)
        euler = np.stack([get("roll_body"), get("pitch_body"), get("yaw_body")], axis=-1)
        q = np.where(valid[:, None], q, euler_to_quat(euler.astype(np.float64)))
    q_list = q.astype(np.float32).tolist()
    thrust_list = thrust.tolist()
    if rates_sp is None:
        mask, rate_list = _ATT_TARGET_IGNORE_RATES, [(0.0, 0.0, 0.0)] * len(q_list)
    else:
        body = np.stack([rates_sp["roll"], rates_sp["pitch"], rates_sp["yaw"]], axis=-1)
        mask = 0
        rate_list = _latest(get("timestamp"), rates_sp["timestamp"], body).tolist()

    def build(i: int) -> mavlink2.MAVLink_message:
        r = rate_list[i]
        return mavlink2.MAVLink_attitude_target_message(
            ms[i], mask, q_list[i], r[0], r[1], r[2], thrust_list[i])
    return build


def _local_position(fields: dict[str, np.ndarray]) -> _Builder:
    get = lambda name: _column(fields, "vehicle_local_position", name)  # noqa: E731
    ms = _time_boot_ms(get("timestamp"))
    cols = np.stack([get(n) for n in ("x", "y", "z", "vx", "vy", "vz")], axis=-1)
    values = cols.astype(np.float32).tolist()

    def build(i: int) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_local_position_ned_message(ms[i], *values[i])
    return build


def _position_target(fields: dict[str, np.ndarray]) -> _Builder:
    topic = "vehicle_local_position_setpoint"
    get = lambda name: _column(fields, topic, name)  # noqa: E731
    ms = _time_boot_ms(get("timestamp"))
    acc = get("acceleration")
    named = {"ax": acc[:, 0], "ay": acc[:, 1], "az": acc[:, 2]}
    cols = np.stack([named[n] if n in named else get(n) for _, n in _POS_TARGET_IGNORE],
                    axis=-1).astype(np.float32)
    bits = np.array([b for b, _ in _POS_TARGET_IGNORE], dtype=np.int64)
    mask = (np.isnan(cols) * bits).sum(axis=1).tolist()
    values = cols.tolist()

    def build(i: int) -> mavlink2.MAVLink_message:
        v = values[i]
        return mavlink2.MAVLink_position_target_local_ned_message(
            ms[i], mavlink2.MAV_FRAME_LOCAL_NED, mask[i], *v)
    return build


def _debug_vect(fields: dict[str, np.ndarray]) -> _Builder:
    get = lambda name: _column(fields, "dob_status", name)  # noqa: E731
    stamp = get("timestamp").astype(np.int64).tolist()
    vectors = [(b"DOB_DHAT", get("d_hat").astype(np.float32).tolist()),
               (b"DOB_ACMD", get("accel_sp_dob").astype(np.float32).tolist())]

    def build(i: int) -> mavlink2.MAVLink_message:  # event i: vector i % 2 of sample i // 2
        name, rows = vectors[i % 2]
        v = rows[i // 2]
        return mavlink2.MAVLink_debug_vect_message(name, stamp[i // 2], v[0], v[1], v[2])
    return build


def _heartbeat(armed: bool) -> _Builder:
    base_mode = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
        mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    status = mavlink2.MAV_STATE_ACTIVE if armed else mavlink2.MAV_STATE_STANDBY

    def build(i: int) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_HEXAROTOR, mavlink2.MAV_AUTOPILOT_PX4, base_mode,
            PX4_MAIN_MODE_POSCTL << 16, status, 3)
    return build


def _param_value(params: dict[str, float | int]) -> _Builder:
    items = []
    for name, value in params.items():
        if len(name) > 16:
            raise InputError(f"parameter {name!r}: MAVLink parameter ids have at most 16 chars")
        if isinstance(value, (bool, int, np.integer)):
            as_float = struct.unpack("<f", struct.pack("<i", int(value)))[0]  # byte-wise
            items.append((name.encode("ascii"), as_float, mavlink2.MAV_PARAM_TYPE_INT32))
        elif isinstance(value, (float, np.floating)):
            items.append((name.encode("ascii"), float(value), mavlink2.MAV_PARAM_TYPE_REAL32))
        else:
            raise InputError(f"parameter {name!r}: value {value!r} is neither int nor float")

    def build(i: int) -> mavlink2.MAVLink_message:
        name, value, kind = items[i]
        return mavlink2.MAVLink_param_value_message(name, value, kind, len(items), i)
    return build


def tlog_bytes(topic_log: TopicLog, *, armed: bool = True) -> bytes:
    """The tlog file contents of a simulated log.

    Parameters
    ----------
    topic_log : TopicLog
        Topics (``timestamp`` [µs since boot]), parameters, ``start_time_utc_us`` [µs since
        the Unix epoch] and ``link_latency_us`` [µs].  Topics without a MAVLink mapping
        (see :data:`TLOG_MAP`) are not sent, as PX4 does not stream them either.
    armed : bool
        Whether the heartbeats report the vehicle armed.

    Returns
    -------
    bytes
        Records of 8-byte big-endian receive time [µs UTC] + MAVLink 2 frame.

    Raises
    ------
    InputError
        A mapped topic lacks a field the message needs, or a parameter is unsuitable.
    """
    topics = topic_log.topics
    builders: list[_Builder] = []
    stamps: list[np.ndarray] = []

    for topic, fields in topics.items():
        if "timestamp" not in fields:
            raise InputError(f"topic {topic!r}: field 'timestamp' is missing")
        _check_timestamps(topic, fields["timestamp"])

    def add(build: _Builder, stamp_us: np.ndarray) -> None:
        builders.append(build)
        stamps.append(np.asarray(stamp_us, dtype=np.int64))

    firsts = [int(f["timestamp"][0]) for f in topics.values() if len(f["timestamp"])]
    lasts = [int(f["timestamp"][-1]) for f in topics.values() if len(f["timestamp"])]
    if firsts:
        t0, t1 = min(firsts), max(lasts)
        add(_heartbeat(armed), np.arange(t0, t1 + 1, _HEARTBEAT_PERIOD_US))
        add(_param_value(topic_log.params), np.full(len(topic_log.params), t0))
    imu = topics.get("sensor_combined")
    makers = {
        "sensor_combined": _highres_imu,
        "vehicle_attitude": lambda f: _attitude_quaternion(
            f, imu, topics.get("vehicle_angular_velocity")),
        "vehicle_attitude_setpoint": lambda f: _attitude_target(
            f, topics.get("vehicle_rates_setpoint")),
        "vehicle_local_position": _local_position,
        "vehicle_local_position_setpoint": _position_target,
    }
    for topic, make in makers.items():
        if topic in topics:
            add(make(topics[topic]), topics[topic]["timestamp"])
    if "dob_status" in topics:
        # two events per sample, DOB_DHAT then DOB_ACMD
        add(_debug_vect(topics["dob_status"]), np.repeat(topics["dob_status"]["timestamp"], 2))

    # events in receive-time order; ties: source order (as added), then row order
    source = np.concatenate([np.full(len(s), k) for k, s in enumerate(stamps)] + [[]])
    row = np.concatenate([np.arange(len(s)) for s in stamps] + [[]])
    when = np.concatenate(stamps + [np.zeros(0, np.int64)])
    source, row = source.astype(np.int64), row.astype(np.int64)
    order = np.lexsort((row, source, when))
    recv_us = (when + int(topic_log.start_time_utc_us) + int(topic_log.link_latency_us))

    out = io.BytesIO()
    mav = mavlink2.MAVLink(out, srcSystem=1, srcComponent=1)
    for k, i, t in zip(source[order].tolist(), row[order].tolist(), recv_us[order].tolist(),
                       strict=True):
        out.write(struct.pack(">Q", t))
        mav.send(builders[k](i))
    return out.getvalue()


def write_tlog(topic_log: TopicLog, path: str | Path, *, armed: bool = True) -> Path:
    """Write a simulated log as a MAVLink 2 telemetry log, atomically.

    Parameters
    ----------
    topic_log : TopicLog
        The log to write (see :func:`tlog_bytes`; it raises the same errors).
    path : str or Path
        Output file (conventionally ``*.tlog``); its folder is created if needed.
    armed : bool
        Whether the heartbeats report the vehicle armed.

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write_bytes(path, tlog_bytes(topic_log, armed=armed))
