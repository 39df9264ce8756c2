"""The topic handlers of the MCAP reader: one small function per message type.

:data:`PX4_HANDLERS` (PX4 uXRCE-DDS topics, by topic name) and :data:`ROS_HANDLERS`
(standard and MAVROS messages, by message type) map a topic's decoded messages onto
candidate sources of the canonical channels; :func:`hexaid.io.mcap_log.read_mcap` picks
each channel's source among them (:mod:`hexaid.io.mcap_log` documents the mapping and the
conversions from ROS ENU / FLU).  Every handler has the signature
``handler(topic, msgs, log_s, cands, conv)``: the topic name, its decoded messages, their
log times [s], the candidates to append to and the set of conversion notes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hexaid.core.rotations import quat_multiply

__all__ = ["Candidate", "PX4_HANDLERS", "ROS_HANDLERS", "field_of", "has_field", "enu_to_ned",
           "flu_to_frd", "quat_enu_flu_to_ned_frd"]

_S2 = np.sqrt(0.5)
#: q(NED <- ENU): 180° about (x + y)/sqrt(2);  q(FLU <- FRD): 180° about x
_Q_NED_ENU = np.array([0.0, _S2, _S2, 0.0])
_Q_FLU_FRD = np.array([0.0, 1.0, 0.0, 0.0])
_RELATIVE_TIMESTAMP_INVALID = 0x7FFFFFFF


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


def field_of(msg: Any, path: str) -> Any:
    for part in path.split("."):
        msg = getattr(msg, part)
    return msg


def has_field(msg: Any, path: str) -> bool:
    try:
        field_of(msg, path)
        return True
    except AttributeError:
        return False


def _vec(msgs: list, path: str, n: int) -> np.ndarray:
    return np.array([list(field_of(m, path))[:n] for m in msgs], dtype=np.float64).reshape(-1, n)


def _scalar(msgs: list, path: str) -> np.ndarray:
    return np.array([float(field_of(m, path)) for m in msgs], dtype=np.float64)


def _xyz(msgs: list, path: str) -> np.ndarray:
    return np.array([[float(field_of(m, f"{path}.{a}")) for a in "xyz"] for m in msgs],
                    dtype=np.float64).reshape(-1, 3)


def _quat_wxyz(msgs: list, path: str) -> np.ndarray:
    return np.array([[float(field_of(m, f"{path}.{a}")) for a in "wxyz"] for m in msgs],
                    dtype=np.float64).reshape(-1, 4)


@dataclass
class Candidate:
    """One possible source of a canonical channel."""

    priority: tuple
    t_native_s: np.ndarray
    base: str          # "px4" (boot clock) or "ros" (header stamp / log clock)
    values: np.ndarray
    source: str
    units: str
    log_s: np.ndarray


# ----------------------------------------------------------------------- handlers

_Cands = dict[str, list[Candidate]]


def _px4_time(msgs: list, with_sample: bool = True) -> np.ndarray:
    ts = _scalar(msgs, "timestamp")
    if with_sample and has_field(msgs[0], "timestamp_sample"):
        tss = _scalar(msgs, "timestamp_sample")
        ts = np.where(tss > 0, tss, ts)
    return ts * 1e-6


def _add(cands: _Cands, name: str, prio: tuple, t: np.ndarray, base: str, v: np.ndarray,
         source: str, units: str, log_s: np.ndarray) -> None:
    cands[name].append(Candidate(prio, t, base, v, source, units, log_s))


def _h_sensor_combined(topic, msgs, log_s, cands, conv) -> None:
    t = _scalar(msgs, "timestamp") * 1e-6
    rel = _scalar(msgs, "accelerometer_timestamp_relative") \
        if has_field(msgs[0], "accelerometer_timestamp_relative") else np.zeros(len(msgs))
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
    if has_field(msgs[0], "thrust_body"):
        thr = -_vec(msgs, "thrust_body", 3)[:, 2]
        src = f"{topic}.thrust_body[2] (negated: positive up)"
    else:
        thr, src = _scalar(msgs, "thrust"), f"{topic}.thrust"
    _add(cands, "thrust_sp", (0,), t, "px4", thr, src, "normalized", log_s)


def _h_thrust_setpoint(topic, msgs, log_s, cands, conv) -> None:
    _add(cands, "thrust_cmd", (0,), _px4_time(msgs, with_sample=False), "px4",
         -_vec(msgs, "xyz", 3)[:, 2],
         f"{topic}.xyz[2] (negated: positive up)", "normalized", log_s)


def _add_position_velocity(topic, msgs, log_s, cands, suffix: str, rank: tuple) -> np.ndarray:
    """PX4's NED ``x, y, z`` [m] and ``vx, vy, vz`` [m/s] of ``msgs`` as the channels
    ``position<suffix>`` and ``velocity<suffix>``; returns the message times [s]."""
    t = _px4_time(msgs)
    pos = np.stack([_scalar(msgs, a) for a in ("x", "y", "z")], axis=1)
    vel = np.stack([_scalar(msgs, a) for a in ("vx", "vy", "vz")], axis=1)
    _add(cands, f"position{suffix}", rank, t, "px4", pos, f"{topic}.x,y,z", "m", log_s)
    _add(cands, f"velocity{suffix}", rank, t, "px4", vel, f"{topic}.vx,vy,vz", "m/s", log_s)
    return t


def _h_local_position(topic, msgs, log_s, cands, conv) -> None:
    _add_position_velocity(topic, msgs, log_s, cands, "", (0,))


def _h_local_position_setpoint(topic, msgs, log_s, cands, conv) -> None:
    t = _add_position_velocity(topic, msgs, log_s, cands, "_sp", (1,))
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
    if has_field(msgs[0], "accel_sp"):
        _add(cands, "accel_sp", (2,), t, "px4", _vec(msgs, "accel_sp", 3), f"{topic}.accel_sp",
             "m/s^2", log_s)


PX4_HANDLERS = {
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
    sec = np.array([float(field_of(m, f"{path}.sec")) for m in msgs])
    nsec = np.array([float(field_of(m, f"{path}.nanosec")) for m in msgs])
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


ROS_HANDLERS = {
    "sensor_msgs/Imu": _h_imu,
    "geometry_msgs/PoseStamped": _h_pose,
    "geometry_msgs/TwistStamped": _h_twist,
    "mavros_msgs/AttitudeTarget": _h_attitude_target,
    "mavros_msgs/PositionTarget": _h_position_target,
}
