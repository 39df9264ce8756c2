"""MCAP importer: counts against mcap's reader, hand-made PX4 and ROS (ENU/FLU) files, damage."""

from __future__ import annotations

import contextlib
import io
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from conftest import real_file, real_params
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer

from hexaid.cli import main
from hexaid.core.rotations import euler_to_quat, quat_to_euler, quat_to_rotmat
from hexaid.errors import LogFormatError
from hexaid.io.mcap_topics import quat_enu_flu_to_ned_frd
from hexaid.io.read import read_flight
from hexaid.sim.px4_topics import TOPICS

MCAPS = real_params("*/*.mcap")
EPOCH_NS = 1_767_225_600 * 10**9


def _info(path: Path) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["info", str(path), "--json", "-"])
    return rc, out.getvalue(), err.getvalue()


# ------------------------------------------------------------------ real files


@pytest.mark.parametrize("path", MCAPS)
def test_counts_equal_mcap_reader(path):
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        counts = Counter(ch.topic for _, ch, _ in reader.iter_messages())
        summary = reader.get_summary()
    expected = {ch.topic: counts.get(ch.topic, 0) for ch in summary.channels.values()}
    f = read_flight(path)
    assert f.format == "mcap"
    assert {k: v.count for k, v in f.topics.items()} == expected
    for v in f.topics.values():
        assert sum(v.instances.values()) == v.count
    rc, out, err = _info(path)
    assert rc == 0, err
    js = json.loads(out)
    assert {k: v["count"] for k, v in js["topics"].items()} == expected


@pytest.mark.parametrize("rel, topic, why", [
    ("pj-official-plugins/test_bad_schema.mcap", "/bad/data", "cannot be decoded"),
    ("pj-official-plugins/test_embedded_timestamp.mcap", "/stamped/value",
     "Message definition not found"),
    ("pj-official-plugins/test_unsupported_encoding.mcap", "/proto/data", "protobuf"),
])
def test_undecodable_topics_are_named_in_a_warning(rel, topic, why):
    f = read_flight(real_file(rel))
    hits = [w for w in f.warnings if w.startswith(topic + ":")]
    assert len(hits) == 1 and why in hits[0]
    others = [w for w in f.warnings if "decoded" in w and not w.startswith(topic)]
    assert not others


def test_zero_message_channel_is_listed():
    f = read_flight(real_file("pj-official-plugins/test_empty_channel.mcap"))
    assert f.topics["/inactive/placeholder"].count == 0
    assert f.topics["/active/data"].count == 50
    assert f.topics["/active/data"].rate_hz == pytest.approx(10.0)


# ------------------------------------------------------------------ hand-made PX4 file

_ROS2 = {"uint64_t": "uint64", "int32_t": "int32", "uint32_t": "uint32", "uint8_t": "uint8",
         "float": "float32", "bool": "bool"}


def _msgdef(topic: str) -> str:
    return "".join(f"{_ROS2[t]}{f'[{n}]' if n else ''} {name}\n" for name, t, n in TOPICS[topic])


def _px4_mcap(path: Path, chunk_size: int = 1 << 20,
              compression: CompressionType = CompressionType.ZSTD) -> dict:
    rng = np.random.default_rng(11)
    n = 100
    ts = 5_000_000 + 4000 * np.arange(n, dtype=np.int64)          # µs since boot, 250 Hz
    acc = np.float32(rng.normal(size=(n, 3)) + [0, 0, -9.81])
    gyro = np.float32(rng.normal(scale=0.1, size=(n, 3)))
    q = euler_to_quat(np.stack([0.1 * np.sin(ts * 1e-6), 0.05 + 0 * ts, 1.0 + 0 * ts], 1))
    q32 = np.float32(q)
    thrust_body = np.float32(np.stack([0 * ts, 0 * ts, -0.4 - 0.001 * np.arange(n)], 1))
    pos = np.float32(rng.normal(size=(n, 3)))
    acc_sp = np.float32(rng.normal(size=(n, 3)))
    d_hat = np.float32(rng.normal(size=(n, 3)))
    topics = {
        "/fmu/out/sensor_combined": ("px4_msgs/msg/SensorCombined", "sensor_combined"),
        "/fmu/out/vehicle_attitude_v1": ("px4_msgs/msg/VehicleAttitude", "vehicle_attitude"),
        "/fmu/out/vehicle_attitude_setpoint_v1": ("px4_msgs/msg/VehicleAttitudeSetpoint",
                                                  "vehicle_attitude_setpoint"),
        "/fmu/out/vehicle_local_position": ("px4_msgs/msg/VehicleLocalPosition",
                                            "vehicle_local_position"),
        "/fmu/out/vehicle_local_position_setpoint": ("px4_msgs/msg/VehicleLocalPositionSetpoint",
                                                     "vehicle_local_position_setpoint"),
        "/fmu/out/vehicle_thrust_setpoint": ("px4_msgs/msg/VehicleThrustSetpoint",
                                             "vehicle_thrust_setpoint"),
        "/fmu/out/hover_thrust_estimate": ("px4_msgs/msg/HoverThrustEstimate",
                                           "hover_thrust_estimate"),
        "/fmu/out/dob_status": ("hexaid_msgs/msg/DobStatus", "dob_status"),
    }
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=compression)
        schemas = {t: w.register_msgdef(name, _msgdef(src)) for t, (name, src) in topics.items()}
        broken = w.register_msgdef("px4_msgs/msg/Broken", "uint64 timestamp\nfoo_msgs/Gone g\n")
        for k in range(n):
            t = int(ts[k])
            log = EPOCH_NS + t * 1000 + int(rng.integers(1, 9)) * 1_000_000  # 1-8 ms late
            z3 = [0.0, 0.0, 0.0]
            msgs = {
                "/fmu/out/sensor_combined": {
                    "timestamp": t, "gyro_rad": gyro[k].tolist(),
                    "accelerometer_timestamp_relative": -500,
                    "accelerometer_m_s2": acc[k].tolist()},
                "/fmu/out/vehicle_attitude_v1": {
                    "timestamp": t, "timestamp_sample": t - 3000, "q": q32[k].tolist(),
                    "delta_q_reset": [1.0, 0, 0, 0]},
                "/fmu/out/vehicle_attitude_setpoint_v1": {
                    "timestamp": t, "q_d": q32[k].tolist(), "thrust_body": thrust_body[k].tolist()},
                "/fmu/out/vehicle_local_position": {
                    "timestamp": t, "timestamp_sample": t - 1000, "x": float(pos[k, 0]),
                    "y": float(pos[k, 1]), "z": float(pos[k, 2]), "vx": 1.0, "vy": 2.0,
                    "vz": 3.0},
                "/fmu/out/vehicle_local_position_setpoint": {
                    "timestamp": t, "acceleration": acc_sp[k].tolist(), "thrust": z3},
                "/fmu/out/vehicle_thrust_setpoint": {
                    "timestamp": t, "timestamp_sample": t - 2000,
                    "xyz": [0.0, 0.0, float(thrust_body[k, 2])]},
                "/fmu/out/hover_thrust_estimate": {
                    "timestamp": t, "timestamp_sample": t, "hover_thrust": 0.45, "valid": True},
                "/fmu/out/dob_status": {
                    "timestamp": t, "d_hat": d_hat[k].tolist(), "accel_sp": acc_sp[k].tolist(),
                    "accel_sp_dob": (acc_sp[k] - d_hat[k]).tolist(), "tau": 0.25,
                    "enabled": True},
            }
            for topic, m in msgs.items():
                w.write_message(topic, schemas[topic], m, log_time=log, publish_time=log)
        w._writer.add_message(  # raw payload on a topic whose schema misses a definition
            channel_id=w._writer.register_channel("/fmu/out/broken", "cdr", broken.id),
            log_time=EPOCH_NS, publish_time=EPOCH_NS, data=b"\x00\x01\x00\x00" + bytes(16))
        w.finish()
    return {"ts": ts, "acc": acc, "gyro": gyro, "q": q32, "thrust_body": thrust_body,
            "pos": pos, "acc_sp": acc_sp, "d_hat": d_hat, "n": n}


def test_hand_made_px4_mcap_values_and_times(tmp_path):
    path = tmp_path / "px4.mcap"
    truth = _px4_mcap(path)
    f = read_flight(path)
    n, ts = truth["n"], truth["ts"]
    # t = 0 at the earliest timestamp, as a ULog's start (timestamp_sample may precede it)
    t0 = ts[0] * 1e-6
    rel = ts * 1e-6 - t0
    acc, gyro = f.channel("accel"), f.channel("gyro")
    np.testing.assert_allclose(acc.t_s, rel - 500e-6, atol=1e-9)
    np.testing.assert_allclose(gyro.t_s, rel, atol=1e-9)
    np.testing.assert_array_equal(acc.values, truth["acc"])
    np.testing.assert_array_equal(gyro.values, truth["gyro"])
    att = f.channel("attitude")
    np.testing.assert_allclose(att.t_s, rel - 3000e-6, atol=1e-9)
    q64 = truth["q"].astype(np.float64)
    np.testing.assert_allclose(att.values, q64 / np.linalg.norm(q64, axis=1, keepdims=True),
                               atol=1e-15)
    assert "vehicle_attitude_v1" in att.source
    sp = f.channel("thrust_sp")
    np.testing.assert_allclose(sp.values, -truth["thrust_body"][:, 2].astype(np.float64))
    np.testing.assert_allclose(sp.t_s, rel, atol=1e-9)
    cmd = f.channel("thrust_cmd")    # a command: published time, not timestamp_sample
    np.testing.assert_allclose(cmd.t_s, rel, atol=1e-9)
    np.testing.assert_allclose(cmd.values, sp.values)
    pos = f.channel("position")
    np.testing.assert_allclose(pos.t_s, rel - 1000e-6, atol=1e-9)
    np.testing.assert_array_equal(pos.values, truth["pos"])
    np.testing.assert_array_equal(f.channel("velocity").values, [[1.0, 2.0, 3.0]] * n)
    asp = f.channel("accel_sp")
    assert asp.source.startswith("/fmu/out/vehicle_local_position_setpoint")
    np.testing.assert_array_equal(asp.values, truth["acc_sp"])
    np.testing.assert_array_equal(f.channel("dob_d_hat").values, truth["d_hat"])
    np.testing.assert_array_equal(f.channel("accel_sp_dob").values,
                                  np.float32(truth["acc_sp"] - truth["d_hat"]))
    np.testing.assert_allclose(f.channel("hover_thrust").values, 0.45, rtol=1e-7)
    # the wall clock of t = 0 is estimated from the log times (delivered 1-8 ms late)
    assert f.info["boot_time_origin_s"] == pytest.approx(t0, abs=1e-12)
    assert f.start_time_utc.timestamp() == pytest.approx(EPOCH_NS * 1e-9 + t0, abs=0.01)
    broken = [w for w in f.warnings if w.startswith("/fmu/out/broken:")]
    assert len(broken) == 1 and "foo_msgs/Gone" in broken[0]
    assert f.topics["/fmu/out/broken"].count == 1
    assert f.topics["/fmu/out/sensor_combined"].count == n
    assert f.topics["/fmu/out/sensor_combined"].rate_hz == pytest.approx(250, rel=0.05)


# ------------------------------------------------------------------ hand-made ROS file

_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
_QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
_VEC3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
_SEP = "=" * 80 + "\n"
POSE_DEF = ("std_msgs/Header header\ngeometry_msgs/Pose pose\n" + _SEP
            + "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\n"
              "geometry_msgs/Quaternion orientation\n" + _SEP
            + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n" + _SEP
            + _QUAT + _SEP + _HEADER)
IMU_DEF = ("std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n"
           "float64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\n"
           "float64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\n"
           "float64[9] linear_acceleration_covariance\n" + _SEP + _QUAT + _SEP + _VEC3 + _SEP
           + _HEADER)

#: (roll, pitch, yaw) of the FLU body in ENU [deg] -> the same attitude in NED/FRD [deg]
POSES = [((0, 0, 0), (0, 0, 90)),         # level, nose east: NED yaw +90
         ((0, 0, 90), (0, 0, 0)),         # nose north
         ((0, 0, -90), (0, 0, 180)),      # nose south
         ((0, 0, 180), (0, 0, -90)),      # nose west
         ((10, 0, 0), (10, 0, 90)),       # right wing down in both
         ((0, 15, 0), (0, -15, 90)),      # FLU +pitch is nose down, FRD +pitch nose up
         ((20, -30, 45), (20, 30, 45))]


def _stamp(t_s: float) -> dict:
    return {"sec": int(t_s), "nanosec": int(round((t_s % 1) * 1e9))}


def _ros_mcap(path: Path) -> None:
    with open(path, "wb") as fh:
        w = Writer(fh)
        pose = w.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_DEF)
        imu = w.register_msgdef("sensor_msgs/msg/Imu", IMU_DEF)
        for k, (enu, _) in enumerate(POSES):
            t = 1_700_000_000.0 + 0.1 * k
            x, y, z, wq = (euler_to_quat(np.radians(enu)))[[1, 2, 3, 0]]
            log = int((t + 0.5) * 1e9)   # recorded half a second after the stamp
            w.write_message("/mavros/local_position/pose", pose, {
                "header": {"stamp": _stamp(t), "frame_id": "map"},
                "pose": {"position": {"x": 1.0, "y": 2.0 + k, "z": 3.0},
                         "orientation": {"x": x, "y": y, "z": z, "w": wq}}},
                log_time=log, publish_time=log)
            w.write_message("/mavros/imu/data", imu, {
                "header": {"stamp": _stamp(t + 0.01), "frame_id": "base_link"},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                "orientation_covariance": [-1.0] + [0.0] * 8,
                "angular_velocity": {"x": 0.1, "y": 0.2, "z": 0.3},
                "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": {"x": 0.5 * k, "y": 1.0, "z": 9.81},
                "linear_acceleration_covariance": [0.0] * 9},
                log_time=log, publish_time=log)
        w.finish()


def test_enu_flu_pose_and_imu_become_ned_frd(tmp_path):
    path = tmp_path / "ros.mcap"
    _ros_mcap(path)
    f = read_flight(path)
    att = f.channel("attitude")
    assert "pose.orientation" in att.source   # the Imu says it has no orientation
    e = np.degrees(quat_to_euler(att.values))
    for k, (_, ned) in enumerate(POSES):
        d = (e[k] - np.array(ned, dtype=float) + 180) % 360 - 180
        assert np.max(np.abs(d)) < 1e-9, (k, e[k], ned)
    np.testing.assert_allclose(f.channel("position").values,
                               [[2.0 + k, 1.0, -3.0] for k in range(len(POSES))], atol=0)
    acc = f.channel("accel")
    np.testing.assert_allclose(acc.values, [[0.5 * k, -1.0, -9.81] for k in range(len(POSES))])
    np.testing.assert_allclose(f.channel("gyro").values, [[0.1, -0.2, -0.3]] * len(POSES))
    # header stamps, not log time; t = 0 at the earliest stamp
    np.testing.assert_allclose(att.t_s, 0.1 * np.arange(len(POSES)), atol=1e-6)
    np.testing.assert_allclose(acc.t_s, 0.01 + 0.1 * np.arange(len(POSES)), atol=1e-6)
    assert f.start_time_utc.timestamp() == pytest.approx(1_700_000_000.0, abs=1e-6)
    assert any("FLU -> FRD" in w and "/mavros/imu/data" in w for w in f.warnings)
    assert any("ENU -> NED" in w and "/mavros/local_position/pose" in w for w in f.warnings)


def test_quaternion_conversion_is_the_frame_change_of_the_rotation():
    T = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]])   # ENU -> NED axes
    S = np.diag([1.0, -1.0, -1.0])                       # FRD -> FLU axes
    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R_ned_frd = quat_to_rotmat(quat_enu_flu_to_ned_frd(q))
    np.testing.assert_allclose(R_ned_frd, T @ quat_to_rotmat(q) @ S, atol=1e-12)


# ------------------------------------------------------------------ damage


def test_flipped_chunk_is_skipped_and_the_rest_imported(tmp_path):
    path = tmp_path / "px4.mcap"
    truth = _px4_mcap(path, chunk_size=4000, compression=CompressionType.NONE)
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) > 5
    victim = chunks[2]
    data = bytearray(path.read_bytes())
    data[victim.chunk_start_offset + victim.chunk_length - 20] ^= 0xFF
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(data)
    f = read_flight(bad)
    assert any(getattr(w, "code", None) == "bad-chunks" and "CRC" in w for w in f.warnings)
    total = sum(t.count for t in f.topics.values())
    assert 0 < total < 8 * truth["n"] + 1
    assert len(f.channel("accel")) < truth["n"]
    rc, out, err = _info(bad)
    assert rc == 0 and "Traceback" not in err


@pytest.mark.parametrize("frac", [0.05, 0.5, 0.97])
def test_truncated_mcap_keeps_what_was_read_or_exits_2(tmp_path, frac):
    path = tmp_path / "px4.mcap"
    truth = _px4_mcap(path, chunk_size=4000)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:int(len(data) * frac)])
    try:
        f = read_flight(cut)
    except LogFormatError as exc:
        assert "cut.mcap" in str(exc) and frac < 0.1
    else:
        assert any(getattr(w, "code", None) == "reading-stopped" for w in f.warnings)
        assert 0 < len(f.channel("accel")) <= truth["n"]
    rc, out, err = _info(cut)
    assert rc in (0, 2) and "Traceback" not in err
    assert rc == 0 or (err.count("\n") == 1 and "cut.mcap" in err)


def test_garbage_after_magic_is_a_log_format_error(tmp_path):
    p = tmp_path / "junk.mcap"
    p.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    with pytest.raises(LogFormatError, match="junk.mcap"):
        read_flight(p)
    rc, out, err = _info(p)
    assert rc == 2 and "junk.mcap" in err and "Traceback" not in err


ATT_TARGET_DEF = ("std_msgs/Header header\nuint8 IGNORE_THRUST = 64\nuint8 IGNORE_ATTITUDE = 128\n"
                  "uint8 type_mask\ngeometry_msgs/Quaternion orientation\n"
                  "geometry_msgs/Vector3 body_rate\nfloat32 thrust\n" + _SEP + _QUAT + _SEP
                  + _VEC3 + _SEP + _HEADER)
POS_TARGET_DEF = ("std_msgs/Header header\nuint8 FRAME_LOCAL_NED = 1\nuint8 coordinate_frame\n"
                  "uint16 type_mask\ngeometry_msgs/Point position\ngeometry_msgs/Vector3 velocity\n"
                  "geometry_msgs/Vector3 acceleration_or_force\nfloat32 yaw\nfloat32 yaw_rate\n"
                  + _SEP + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n" + _SEP
                  + _VEC3 + _SEP + _HEADER)
TWIST_DEF = ("std_msgs/Header header\ngeometry_msgs/Twist twist\n" + _SEP
             + "MSG: geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\n"
               "geometry_msgs/Vector3 angular\n" + _SEP + _VEC3 + _SEP + _HEADER)


def test_mavros_setpoints_respect_type_mask_and_frames(tmp_path):
    path = tmp_path / "mavros.mcap"
    v3 = lambda x, y, z: {"x": x, "y": y, "z": z}  # noqa: E731
    with open(path, "wb") as fh:
        w = Writer(fh)
        att = w.register_msgdef("mavros_msgs/msg/AttitudeTarget", ATT_TARGET_DEF)
        pos = w.register_msgdef("mavros_msgs/msg/PositionTarget", POS_TARGET_DEF)
        tw = w.register_msgdef("geometry_msgs/msg/TwistStamped", TWIST_DEF)
        for k, mask in enumerate((0, 128, 64, 0)):
            t = 1_700_000_000.0 + 0.1 * k
            w.write_message("/mavros/setpoint_raw/target_attitude", att, {
                "header": {"stamp": _stamp(t), "frame_id": ""}, "type_mask": mask | 7,
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},  # ENU yaw 0
                "body_rate": v3(0.0, 0.0, 0.0), "thrust": 0.6 if mask != 64 else 9.0},
                log_time=int(t * 1e9))
        for k, (frame, mask) in enumerate(((1, 0), (1, 448), (8, 0), (1, 0))):
            t = 1_700_000_000.0 + 0.1 * k
            w.write_message("/mavros/setpoint_raw/target_local", pos, {
                "header": {"stamp": _stamp(t), "frame_id": ""}, "coordinate_frame": frame,
                "type_mask": mask, "position": v3(1.0, 2.0, 3.0), "velocity": v3(0.1, 0.2, 0.3),
                "acceleration_or_force": v3(4.0, 5.0, 6.0), "yaw": 0.0, "yaw_rate": 0.0},
                log_time=int(t * 1e9))
            w.write_message("/mavros/local_position/velocity_local", tw, {
                "header": {"stamp": _stamp(t), "frame_id": "map"},
                "twist": {"linear": v3(1.0, 2.0, 3.0), "angular": v3(0.0, 0.0, 0.0)}},
                log_time=int(t * 1e9))
        w.finish()
    f = read_flight(path)
    asp = f.channel("attitude_sp")
    assert len(asp) == 3
    np.testing.assert_allclose(np.degrees(quat_to_euler(asp.values)), [[0, 0, 90]] * 3,
                               atol=1e-9)
    np.testing.assert_allclose(f.channel("thrust_sp").values, [0.6, 0.6, 0.6], rtol=1e-7)
    # frame 8 (BODY_NED) is not a local setpoint; mask 448 ignores the acceleration
    np.testing.assert_allclose(f.channel("position_sp").values, [[2.0, 1.0, -3.0]] * 3)
    np.testing.assert_allclose(f.channel("velocity_sp").values, [[0.2, 0.1, -0.3]] * 3)
    acc_sp = f.channel("accel_sp")
    np.testing.assert_allclose(acc_sp.values, [[5.0, 4.0, -6.0]] * 2)
    np.testing.assert_allclose(acc_sp.t_s, [0.0, 0.3], atol=1e-6)
    np.testing.assert_allclose(f.channel("velocity").values, [[2.0, 1.0, -3.0]] * 4)
    assert any("PositionTarget converted ENU -> NED" in w for w in f.warnings)
    assert any("1 messages in frames [8]" in w for w in f.warnings)


def test_px4_and_ros_clocks_mixed_are_aligned_on_the_log_clock(tmp_path):
    path = tmp_path / "mixed.mcap"
    boot_us = 7_000_000 + 10_000 * np.arange(20)        # PX4 boot clock
    wall = 1_700_000_000.0 + 0.01 * np.arange(20)        # the same instants, ROS clock
    with open(path, "wb") as fh:
        w = Writer(fh)
        sc = w.register_msgdef("px4_msgs/msg/SensorCombined", _msgdef("sensor_combined"))
        pose = w.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_DEF)
        for k in range(20):
            log = int(round(wall[k] * 1e9)) + 2_000_000  # both recorded 2 ms late
            w.write_message("/fmu/out/sensor_combined", sc, {
                "timestamp": int(boot_us[k]), "gyro_rad": [0.0, 0.0, 0.0],
                "accelerometer_m_s2": [0.0, 0.0, -9.8]}, log_time=log)
            w.write_message("/mavros/local_position/pose", pose, {
                "header": {"stamp": _stamp(wall[k]), "frame_id": "map"},
                "pose": {"position": {"x": 0.0, "y": 0.0, "z": 1.0},
                         "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}},
                log_time=log)
        w.finish()
    f = read_flight(path)
    mixed = [w for w in f.warnings if "are mixed" in w]
    assert len(mixed) == 1 and "offset 1699999993.002000 s" in mixed[0]
    acc, pos = f.channel("accel"), f.channel("position")
    # PX4 samples land 2 ms after the poses (the recorder's delay is in the offset)
    np.testing.assert_allclose(acc.t_s - pos.t_s, 0.002, atol=1e-6)
    np.testing.assert_allclose(pos.t_s, 0.01 * np.arange(20), atol=1e-6)
    assert f.info["boot_time_origin_s"] is None
