"""The PX4 uORB topics the simulator produces, as one schema shared by the three writers.

A simulated log is a :class:`TopicLog`: for each topic, a dict of field -> array whose
first axis is the message index (``timestamp`` in µs since boot, uint64).  Array fields
have shape (N, k).  Field names and types follow PX4's ``msg/*.msg`` definitions (v1.14
generation; :data:`OLD_ATTITUDE_SETPOINT` is the pre-v1.12 one with Euler angles and a
scalar thrust), plus one custom topic, ``dob_status``, for the online DOB.

The ULog writer writes these topics as they are; the tlog writer maps them onto MAVLink
messages and the MCAP writer onto ``/fmu/out/<topic>`` with ``px4_msgs/msg/<Name>``
schemas (see :data:`MAVLINK_MAP`, :data:`ROS2_TYPES`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["TOPICS", "OLD_ATTITUDE_SETPOINT", "ROS2_TYPES", "TopicLog", "empty_topic"]

#: topic -> [(field, ULog type, array length or 0 for a scalar)], in message order
TOPICS: dict[str, list[tuple[str, str, int]]] = {
    "sensor_combined": [
        ("timestamp", "uint64_t", 0),
        ("gyro_rad", "float", 3),
        ("gyro_integral_dt", "uint32_t", 0),
        ("accelerometer_timestamp_relative", "int32_t", 0),
        ("accelerometer_m_s2", "float", 3),
        ("accelerometer_integral_dt", "uint32_t", 0),
        ("accelerometer_clipping", "uint8_t", 0),
        ("gyro_clipping", "uint8_t", 0),
        ("accel_calibration_count", "uint8_t", 0),
        ("gyro_calibration_count", "uint8_t", 0),
    ],
    "vehicle_attitude": [
        ("timestamp", "uint64_t", 0),
        ("timestamp_sample", "uint64_t", 0),
        ("q", "float", 4),
        ("delta_q_reset", "float", 4),
        ("quat_reset_counter", "uint8_t", 0),
    ],
    "vehicle_attitude_setpoint": [
        ("timestamp", "uint64_t", 0),
        ("yaw_sp_move_rate", "float", 0),
        ("q_d", "float", 4),
        ("thrust_body", "float", 3),
        ("reset_integral", "bool", 0),
        ("fw_control_yaw_wheel", "bool", 0),
    ],
    # output of the attitude controller (px4 profile): body rate setpoint [rad/s, FRD]
    "vehicle_rates_setpoint": [
        ("timestamp", "uint64_t", 0),
        ("roll", "float", 0),
        ("pitch", "float", 0),
        ("yaw", "float", 0),
        ("thrust_body", "float", 3),
        ("reset_integral", "bool", 0),
    ],
    # the gyro after IMU_GYRO_CUTOFF (px4 profile) [rad/s, FRD]
    "vehicle_angular_velocity": [
        ("timestamp", "uint64_t", 0),
        ("timestamp_sample", "uint64_t", 0),
        ("xyz", "float", 3),
        ("xyz_derivative", "float", 3),
    ],
    "vehicle_thrust_setpoint": [
        ("timestamp", "uint64_t", 0),
        ("timestamp_sample", "uint64_t", 0),
        ("xyz", "float", 3),
    ],
    "vehicle_local_position": [
        ("timestamp", "uint64_t", 0),
        ("timestamp_sample", "uint64_t", 0),
        ("x", "float", 0),
        ("y", "float", 0),
        ("z", "float", 0),
        ("vx", "float", 0),
        ("vy", "float", 0),
        ("vz", "float", 0),
        ("ax", "float", 0),
        ("ay", "float", 0),
        ("az", "float", 0),
        ("heading", "float", 0),
        ("xy_valid", "bool", 0),
        ("z_valid", "bool", 0),
        ("v_xy_valid", "bool", 0),
        ("v_z_valid", "bool", 0),
    ],
    # output of the position controller: the acceleration it demands (before the DOB)
    "vehicle_local_position_setpoint": [
        ("timestamp", "uint64_t", 0),
        ("x", "float", 0),
        ("y", "float", 0),
        ("z", "float", 0),
        ("vx", "float", 0),
        ("vy", "float", 0),
        ("vz", "float", 0),
        ("acceleration", "float", 3),
        ("thrust", "float", 3),
        ("yaw", "float", 0),
        ("yawspeed", "float", 0),
    ],
    "trajectory_setpoint": [
        ("timestamp", "uint64_t", 0),
        ("position", "float", 3),
        ("velocity", "float", 3),
        ("acceleration", "float", 3),
        ("jerk", "float", 3),
        ("yaw", "float", 0),
        ("yawspeed", "float", 0),
    ],
    "hover_thrust_estimate": [
        ("timestamp", "uint64_t", 0),
        ("timestamp_sample", "uint64_t", 0),
        ("hover_thrust", "float", 0),
        ("hover_thrust_var", "float", 0),
        ("accel_innov", "float", 0),
        ("accel_innov_var", "float", 0),
        ("accel_innov_test_ratio", "float", 0),
        ("accel_noise_var", "float", 0),
        ("valid", "bool", 0),
    ],
    # custom (hexaid simulator): the online DOB of Fig. 4
    "dob_status": [
        ("timestamp", "uint64_t", 0),
        ("d_hat", "float", 3),          # d̂ [m/s², NED]
        ("accel_sp", "float", 3),       # position controller command ẍ_d [m/s², NED]
        ("accel_sp_dob", "float", 3),   # compensated command ẍ_d - d̂ [m/s², NED]
        ("tau", "float", 0),            # Q-filter τ [s]
        ("enabled", "bool", 0),
    ],
}

#: the pre-v1.12 attitude setpoint (Euler angles and a scalar thrust, PX4 1.x of 2016)
OLD_ATTITUDE_SETPOINT: list[tuple[str, str, int]] = [
    ("timestamp", "uint64_t", 0),
    ("roll_body", "float", 0),
    ("pitch_body", "float", 0),
    ("yaw_body", "float", 0),
    ("yaw_sp_move_rate", "float", 0),
    ("q_d", "float", 4),
    ("q_d_valid", "bool", 0),
    ("thrust", "float", 0),
]

#: topic -> ROS 2 message type of the MCAP writer (px4_msgs, uXRCE-DDS bridge)
ROS2_TYPES: dict[str, str] = {
    "sensor_combined": "px4_msgs/msg/SensorCombined",
    "vehicle_attitude": "px4_msgs/msg/VehicleAttitude",
    "vehicle_attitude_setpoint": "px4_msgs/msg/VehicleAttitudeSetpoint",
    "vehicle_thrust_setpoint": "px4_msgs/msg/VehicleThrustSetpoint",
    "vehicle_rates_setpoint": "px4_msgs/msg/VehicleRatesSetpoint",
    "vehicle_angular_velocity": "px4_msgs/msg/VehicleAngularVelocity",
    "vehicle_local_position": "px4_msgs/msg/VehicleLocalPosition",
    "vehicle_local_position_setpoint": "px4_msgs/msg/VehicleLocalPositionSetpoint",
    "trajectory_setpoint": "px4_msgs/msg/TrajectorySetpoint",
    "hover_thrust_estimate": "px4_msgs/msg/HoverThrustEstimate",
    "dob_status": "hexaid_msgs/msg/DobStatus",
}

_NP_TYPES = {
    "uint64_t": np.uint64, "int64_t": np.int64, "uint32_t": np.uint32, "int32_t": np.int32,
    "uint16_t": np.uint16, "int16_t": np.int16, "uint8_t": np.uint8, "int8_t": np.int8,
    "float": np.float32, "double": np.float64, "bool": np.bool_, "char": np.uint8,
}


def numpy_type(ulog_type: str):
    """numpy scalar type of a ULog field type."""
    return _NP_TYPES[ulog_type]


def empty_topic(topic: str, n: int, schema: list[tuple[str, str, int]] | None = None
                ) -> dict[str, np.ndarray]:
    """Zero-filled field arrays for ``n`` messages of ``topic``."""
    schema = schema if schema is not None else TOPICS[topic]
    out: dict[str, np.ndarray] = {}
    for name, typ, count in schema:
        shape = (n, count) if count else (n,)
        out[name] = np.zeros(shape, dtype=_NP_TYPES[typ])
    return out


@dataclass
class TopicLog:
    """A simulated log in PX4 terms, ready for the ULog, tlog and MCAP writers.

    Attributes
    ----------
    topics : dict[str, dict[str, ndarray]]
        topic -> field -> array (first axis = message).  ``timestamp`` [µs since boot].
    schemas : dict[str, list]
        topic -> field list (default :data:`TOPICS`; :data:`OLD_ATTITUDE_SETPOINT` for the
        old attitude-setpoint generation).
    params : dict[str, float | int]
        PX4 parameters written into the log.
    info : dict[str, str]
        ULog info (``sys_name``, ``ver_sw``, ``sys_mav_type`` ...).
    start_time_utc_us : int
        Wall-clock time of boot [µs since the Unix epoch] (tlog receive stamps, MCAP log time).
    link_latency_us : int
        Telemetry latency the tlog writer adds to its receive stamps [µs].
    """

    topics: dict[str, dict[str, np.ndarray]]
    schemas: dict[str, list[tuple[str, str, int]]] = field(default_factory=lambda: dict(TOPICS))
    params: dict[str, Any] = field(default_factory=dict)
    info: dict[str, str] = field(default_factory=dict)
    start_time_utc_us: int = 1_767_225_600_000_000  # 2026-01-01T00:00:00Z
    link_latency_us: int = 20_000
